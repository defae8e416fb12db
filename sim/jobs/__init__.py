"""sim.jobs."""
