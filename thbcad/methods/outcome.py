"""What a method hands back to :func:`thbcad.parameterize`: one value instead of a positional tuple."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from ..frozen import freeze_fields
from ..splines.thb import THBSpline
from .adaptive import Iteration, LoopResult

__all__ = ["MethodOutcome"]


@dataclass(frozen=True)
class MethodOutcome:
    """The map a method computed and how it got there.

    Attributes:
        spline: the map s: [0,1]^2 -> R^2 in the input's units.
        history: one :class:`~thbcad.methods.adaptive.Iteration` per solve of the adaptive loop.
        stopped_by: why the loop stopped (:data:`thbcad.methods.adaptive.STOP_REASONS`).
        lam: the weight lambda of the quadratic functional that was used (NaN where none applies).
        exact_boundary: the boundary coefficients were fixed from exact curves (the paper's Remark 1).
        timings: seconds per stage.
        details: method-specific report entries (kink lines, Gauss-Newton iterations, BEM unknowns, ...).
        quality: the :class:`thbcad.quality.QualityReport` of ``spline`` against the boundary when the method
            already assessed it (``auto`` does, to choose), else None.
        boundary: the boundary the map was made for and ``quality`` measured against when it is not the input's
            (auto's bilinear map: the input's samples at chord-length parameters), else None.
    """

    spline: THBSpline
    history: tuple[Iteration, ...]
    stopped_by: str
    lam: float
    exact_boundary: bool = False
    timings: Mapping[str, float] = field(default_factory=dict)
    details: Mapping[str, Any] = field(default_factory=dict)
    quality: Any = None
    boundary: Any = None

    def __post_init__(self) -> None:
        freeze_fields(self, mappings=("timings", "details"), sequences=("history",))

    @classmethod
    def from_loop(cls, loop: LoopResult, lam: float, exact_boundary: bool = False,
                  timings: Mapping[str, float] | None = None, details: Mapping[str, Any] | None = None
                  ) -> "MethodOutcome":
        """The outcome of a run of :func:`~thbcad.methods.adaptive.refine_loop`."""
        return cls(loop.spline, tuple(loop.history), loop.stopped_by, float(lam), bool(exact_boundary),
                   timings or {}, details or {})
