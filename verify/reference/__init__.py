"""Independent references: recursive Newton–Euler, the paper's closed forms, the control laws, mechanics."""
