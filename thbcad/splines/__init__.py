"""Spline core: 1-D B-splines, hierarchies of cells, THB spaces and splines, quadrature."""

from .thb import THBSpace, THBSpline

__all__ = ["THBSpace", "THBSpline"]
