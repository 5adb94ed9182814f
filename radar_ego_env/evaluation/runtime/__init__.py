"""Run infrastructure shared by every job: the episode runner (process pool or Ray),
output folders, progress stores and resume, the run's pre-flight checks."""
