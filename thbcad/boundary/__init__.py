"""The boundary of a planar domain: a closed CCW curve with four corners and parameters on d[0,1]^2.

:class:`Boundary` is the input b: d[0,1]^2 -> dOmega of Falini, Speh & Juttler (2015, section 1.3), built from
points, a callable, B-spline curves or a file; :mod:`.corners` chooses or checks its four corners,
:mod:`.kinks` finds the sharp turns inside its sides, :mod:`.checks` validates the ring.
"""

from .boundary import Boundary, samples_deviation
from .corners import choose_corners
from .kinks import KINK_ANGLE_DEG, Kink, is_kink, kink_penalties
from ..geometry.polygon import turning_angles
from ..io.points import read_points

__all__ = ["Boundary", "samples_deviation", "Kink", "KINK_ANGLE_DEG", "is_kink", "kink_penalties", "choose_corners",
           "turning_angles", "read_points"]
