"""Isogeometric collocation BEM for the 2-D Laplace-Dirichlet problem and the harmonic map onto the unit
square (Falini, Speh, Juttler 2015, section 5.2-5.3).

The data path: :mod:`.periodic_spline` (1-periodic spline spaces) -> :mod:`.spaces` (the boundary and data
splines) -> :mod:`.quadrature` (rules on [0, 1]) -> :mod:`.panels` (the boundary at the Gauss points) ->
:mod:`.kernels` (kernel integrals on panels: far, singular, nearly singular) -> :mod:`.assembly`
(:class:`LaplaceBEM`: the collocation system, solved by :meth:`LaplaceBEM.solve`) -> :mod:`.evaluation`
(:class:`LaplaceSolution`: flux and representation formula, with :mod:`.near_field` and :mod:`.tree`) ->
:mod:`.harmonic` (:class:`HarmonicMap`).
"""

from .assembly import LaplaceBEM
from .evaluation import LaplaceSolution
from .harmonic import HarmonicMap, harmonic_map, harmonic_map_from_curves
from .quadrature import gauss_rule01, log_gauss_rule
from .spaces import KINK_ANGLE, CurveBoundary, curve_boundary_space, periodic_space

__all__ = ["LaplaceBEM", "LaplaceSolution", "HarmonicMap", "harmonic_map", "harmonic_map_from_curves",
           "gauss_rule01", "log_gauss_rule", "periodic_space", "curve_boundary_space", "CurveBoundary",
           "KINK_ANGLE"]
