"""Geometry of hedgehog particles: polygons, segment tests and the spike-edge narrow phase.

``narrowphase`` is the vectorised numpy reference; ``kernels`` holds the compiled (numba)
kernels the step runs by default, tested against it (see ``docs/performance.md``).
"""
