"""Splitting a planar face into conforming four-sided patches, each parameterized by one THB map.

:class:`Region` holds the face's loops (outer and holes) as dense rings; :func:`split_region` cuts it into
four-sided patches that meet corner to corner along straight cuts (:mod:`thbcad.layout.patches`);
:func:`snap_straight_sides` makes a patch map reproduce its straight sides exactly, so that neighbouring
patches share their interfaces (:mod:`thbcad.layout.interfaces`); :func:`simplified` merges the features of a
polyline region smaller than a share of the tolerance first (:mod:`thbcad.layout.simplify`).
"""

from .interfaces import snap_straight_sides
from .patches import Interface, Patch, PatchLayout, PatchSide, patch_boundaries, split_region
from .region import Region
from .simplify import SIMPLIFICATION_SHARE, Simplification, simplified

__all__ = ["Region", "Patch", "PatchSide", "PatchLayout", "Interface", "split_region", "patch_boundaries",
           "snap_straight_sides",
           "Simplification", "simplified", "SIMPLIFICATION_SHARE"]
