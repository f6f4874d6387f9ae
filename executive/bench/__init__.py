"""Benchmarks of the executive: the tick overhead of a mission tree and the paper's evaluation protocol in simulation (`geff bench executive|missions`)."""
