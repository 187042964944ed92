"""corract: inter-frame correlation ACT, its baselines and the tools to reproduce the paper."""

__version__ = "0.1.0"
