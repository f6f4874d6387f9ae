"""GeFF perception: frames in; language queries, clusters, the 2D semantic grid and geometry out.

Imports `drivers` (frame types) only.
"""
