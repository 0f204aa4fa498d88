"""srwbc_viz: singularity-robust prioritized whole-body control, simulated and explored in a browser."""

__version__ = "0.1.0"
