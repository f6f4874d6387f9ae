"""Hardware layer: transports, Unitree wire codecs, device drivers, cameras, clocks.

Imports nothing above it. See docs/ARCHITECTURE.md for the layer map.
"""
