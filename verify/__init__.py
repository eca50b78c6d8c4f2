"""underact.verify — checkers: model properties, independent references, compiled-code comparisons.

``verify`` may import ``derive``; the references here are built independently of
``derive``'s expressions (sympy.physics.mechanics, recursive Newton–Euler, the paper's
closed forms), so comparisons against them prove something.
"""
