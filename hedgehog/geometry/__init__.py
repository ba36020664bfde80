"""Geometry of hedgehog particles: polygons, segment tests and the spike-edge narrow phase."""
