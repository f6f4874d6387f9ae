"""Built-in world files (package data), read by `sim.catalog`."""
