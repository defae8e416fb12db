"""Floor 10, what a user runs: the ``keepsim`` command (:mod:`.cli`) and its jobs (run, compare, sweep,
revisit, screen, export, demo, docs). The only floor that may import policies: a job chooses a policy by
name and hands it to the engine."""
