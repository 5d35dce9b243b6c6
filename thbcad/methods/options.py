"""Settings of the methods, in typed groups: the space and the adaptive loop, Gauss-Newton, the BEM, the quality
stage.

Each group is a frozen value that checks itself on construction, so a bad setting is refused with a
:class:`~thbcad.errors.ParameterizationError` before any work is done.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import ParameterizationError
from ..splines.bspline import MAX_DEGREE
from .functionals import FUNCTIONALS

__all__ = ["DEFAULT_MAX_LEVELS", "DEFAULT_MAX_ITERATIONS", "BOXES", "FitOptions", "NonlinearOptions",
           "IndirectOptions", "ImproveOptions", "MethodSettings"]

#: Levels a hierarchy may reach unless asked otherwise (cells of level DEFAULT_MAX_LEVELS - 1 are not refined).
DEFAULT_MAX_LEVELS = 12
#: Solves of the adaptive loop at most, unless asked otherwise.
DEFAULT_MAX_ITERATIONS = 25
#: The bounding boxes whose diagonal a relative error may refer to (:func:`thbcad.geometry.polygon.box_diagonal`).
BOXES = ("axis", "oriented")


def _pair(value: int | Sequence[int], what: str) -> tuple[int, int]:
    try:
        pair = tuple(int(d) for d in np.broadcast_to(np.atleast_1d(value), (2,)))
    except (TypeError, ValueError):
        raise ParameterizationError(f"{what} must be an integer or a pair of integers, got {value!r}") from None
    return pair  # type: ignore[return-value]


@dataclass(frozen=True)
class FitOptions:
    """The spline space and the adaptive refine-and-solve loop (paper section 3.2).

    Attributes:
        degree: bidegree (p, q), each 1..5 (an int gives p = q).
        elements: level-0 elements per direction.
        tol: tolerance of the relative error the loop drives down (relative to the bounding-box diagonal).
        max_levels: levels the hierarchy may reach.
        max_iterations: solves of the loop at most.
        lam: weight lambda of the quadratic functional (None: the method's default).
        functional: "uniformity" (Q_u) or "length" (Q_l).
        box: "axis" (the paper's measure) or "oriented" for the diagonal errors refer to.
        exact: keep exact B-spline side curves exactly where the space can represent them (Remark 1).
        neighbours: cells marked on either side of a marked boundary cell (None: ceil((p + 1) / 2)).
        kinks: C0 knot lines through the kinks inside sides (:mod:`thbcad.splines.knots`).
        scaled_energy: the linear method's functional weighed by 4^-level on every leaf cell, so that the fit keeps
            converging at kinks (see :mod:`thbcad.methods.linear`).
    """

    degree: tuple[int, int] = (3, 3)
    elements: tuple[int, int] = (4, 4)
    tol: float = 1e-5
    max_levels: int = DEFAULT_MAX_LEVELS
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    lam: float | None = None
    functional: str = "uniformity"
    box: str = "axis"
    exact: bool = True
    neighbours: int | None = None
    kinks: bool = True
    scaled_energy: bool = False

    def __post_init__(self) -> None:
        degree = _pair(self.degree, "degree")
        if not all(1 <= d <= MAX_DEGREE for d in degree):
            raise ParameterizationError(f"degree {degree} is out of range: use integers from 1 to {MAX_DEGREE}")
        object.__setattr__(self, "degree", degree)
        object.__setattr__(self, "elements", _pair(self.elements, "elements"))
        try:
            tol = float(self.tol)
        except (TypeError, ValueError):
            tol = math.nan
        if not (math.isfinite(tol) and tol > 0):
            raise ParameterizationError(f"tol must be a positive number, got {self.tol!r}")
        object.__setattr__(self, "tol", tol)
        if int(self.max_levels) < 1:
            raise ParameterizationError(f"max_levels must be at least 1, got {self.max_levels!r}")
        object.__setattr__(self, "max_levels", int(self.max_levels))
        object.__setattr__(self, "max_iterations", int(self.max_iterations))
        if self.box not in BOXES:
            raise ParameterizationError(f"box must be 'axis' or 'oriented', not {self.box!r}")
        functional = str(self.functional).lower()
        if functional not in FUNCTIONALS:
            raise ParameterizationError(f"unknown functional {self.functional!r}; use 'length' or 'uniformity'")
        object.__setattr__(self, "functional", functional)
        object.__setattr__(self, "kinks", bool(self.kinks))
        object.__setattr__(self, "scaled_energy", bool(self.scaled_energy))


@dataclass(frozen=True)
class NonlinearOptions:
    """Gauss-Newton on the quality functionals (paper section 4, :func:`thbcad.methods.nonlinear.optimize`).

    Attributes:
        weights: omega for "u", "l", "o", "s", "e" (None: the paper's s = 1, e = 0.001), or "auto" for the
            schedule of :func:`thbcad.methods.nonlinear.optimize_auto`.
        max_iter: Gauss-Newton iterations at most (the paper used 90).
        untangle: weight of the term penalising det J below a small positive threshold (None: off).
    """

    weights: Mapping[str, float] | str | None = None
    max_iter: int = 90
    untangle: float | None = None

    def __post_init__(self) -> None:
        if int(self.max_iter) < 0:
            raise ParameterizationError(f"max_iter must be non-negative, got {self.max_iter!r}")
        object.__setattr__(self, "max_iter", int(self.max_iter))

    @property
    def auto_weights(self) -> bool:
        """Whether the weights follow the ``auto`` schedule."""
        return isinstance(self.weights, str) and self.weights.lower() == "auto"


@dataclass(frozen=True)
class IndirectOptions:
    """The indirect method's boundary element method (paper section 5).

    Attributes:
        bem_elements: boundary elements of the BEM (None: chosen from the boundary's size).
    """

    bem_elements: int | None = None

    def __post_init__(self) -> None:
        value = self.bem_elements
        if value is None:
            return
        try:
            ok = int(value) == value and int(value) >= 1
        except (TypeError, ValueError):
            ok = False
        if not ok:  # 0 or a negative number would make the BEM refine without bound
            raise ParameterizationError(f"bem_elements must be a positive integer (or None: from the boundary's "
                                        f"size), got {value!r}")
        object.__setattr__(self, "bem_elements", int(value))


@dataclass(frozen=True)
class ImproveOptions:
    """The quality stage after the method (:func:`thbcad.methods.improve.improve`).

    The stage is deterministic: it stops at ``improve_max_iter`` iterations or earlier at a stationary point
    (or when no step passes the certificate), so its result does not depend on the machine or its load. The
    time limit is only a safety cap against pathological inputs (a line search refused by the certificate over
    and over); when it is reached the stage's ``reason`` is ``"time"`` and the result may depend on the load.

    Attributes:
        improve: run the stage on the method's certified map. None (default): on for a single-patch map made by
            method "auto", off for the patches of a split face (the stage would run once per patch, and a split
            outline may have hundreds) and after the other methods; True: on every map, every patch of a split
            face included; False: never.
        improve_max_iter: quasi-Newton iterations at most (default 20: on G+Smo's ``male`` the bound reaches its
            limit within 8 iterations and the stage takes about the map's time; see BENCHMARKS.md).
        improve_time_factor: safety cap: the stage stops after the iteration that ends past this many times the
            time the method took to make the map, and at least 5 s (:func:`thbcad.methods.improve.time_cap`;
            default 10: reached only under pathology, not in the normal case, where the iteration count or
            convergence stops it first).
    """

    improve: bool | None = None
    improve_max_iter: int = 20
    improve_time_factor: float = 10.0

    def __post_init__(self) -> None:
        if self.improve is not None and not isinstance(self.improve, (bool, np.bool_)):
            raise ParameterizationError(f"improve must be True, False or None, got {self.improve!r}")
        if int(self.improve_max_iter) < 0:
            raise ParameterizationError(f"improve_max_iter must be non-negative, got {self.improve_max_iter!r}")
        object.__setattr__(self, "improve_max_iter", int(self.improve_max_iter))
        try:
            factor = float(self.improve_time_factor)
        except (TypeError, ValueError):
            factor = math.nan
        if not (math.isfinite(factor) and factor >= 0):
            raise ParameterizationError(f"improve_time_factor must be a non-negative number, got "
                                        f"{self.improve_time_factor!r}")
        object.__setattr__(self, "improve_time_factor", factor)

    def enabled(self, method: str, patch: bool = False) -> bool:
        """Whether the stage runs after ``method``: ``improve`` if given, else only after "auto" and not on
        the patches of a split face (``patch``)."""
        return bool(method == "auto" and not patch if self.improve is None else self.improve)


@dataclass(frozen=True)
class MethodSettings:
    """Everything a method of :data:`thbcad.methods.registry.METHODS` is run with."""

    fit: FitOptions = field(default_factory=FitOptions)
    nonlinear: NonlinearOptions = field(default_factory=NonlinearOptions)
    indirect: IndirectOptions = field(default_factory=IndirectOptions)
    #: called with each :class:`~thbcad.methods.adaptive.Iteration` (progress display)
    callback: Callable[[Any], None] | None = None
    #: the quality stage after the method (run by :func:`thbcad.parameterize`, not by the method)
    improve: ImproveOptions = field(default_factory=ImproveOptions)
    #: a split into patches follows when this map is not certified within the tolerance (``auto`` then spends
    #: little time where only the split can help; see :func:`thbcad.methods.registry.auto`)
    split_follows: bool = False
    #: the map is one patch of a split face: ``auto`` ends at its first certified map within the tolerance
    #: instead of spending more time on a higher scaled Jacobian (the face's quality is its layout's, and a
    #: split outline has thousands of patches)
    patch_of_split: bool = False
