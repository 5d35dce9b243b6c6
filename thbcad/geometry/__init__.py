"""Plane geometry the rest of thbcad builds on: the unit square's sides, polygons, B-spline curves, frames."""
