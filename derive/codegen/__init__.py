"""From symbolic model and controllers to CasADi Functions and firmware-ready C."""
