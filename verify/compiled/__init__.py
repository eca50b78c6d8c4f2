"""Compiled generated C: strict builds, comparisons with the reference, sanitizers, the Cortex-M4F target."""
