"""Closed-loop simulation, scenario files, the claims they judge, plots."""
