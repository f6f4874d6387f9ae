"""The GeFF skills as py_trees behaviours, with safety guards and recoveries.

Imports `motion`, `perception`, `drivers`; never `sim`.
"""
