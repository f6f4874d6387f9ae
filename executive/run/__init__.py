"""Running a mission: the tree built from its steps, the runner, the run log, watchers and network faults."""
