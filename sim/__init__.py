"""The simulated capture bench: PIPER_X arm, compliant dual-axis stage, cameras, scenarios."""
