"""sim.kernels."""
