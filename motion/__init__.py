"""Planners: the Z1 model (URDF + pinocchio), IK, OMPL arm planning, ruckig trajectories,
affordance-aware grid planning, path following, frontier exploration.

Imports `perception` (grid types) and `drivers` (message types); never `sim`.
"""
