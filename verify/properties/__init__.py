"""Model properties the control proofs assume: certificates, bounds, set points."""
