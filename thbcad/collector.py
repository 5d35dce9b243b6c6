"""The cyclic garbage collector paused while a split face makes its many small objects.

CPython frees an object when its last reference goes (reference counting); the cyclic collector only finds
groups of objects that refer to each other in a cycle, and to do so it walks every tracked container object of a
generation whenever that generation has filled. A split face makes hundreds of thousands of small objects that
live to its end (patch sides, boundaries, reports, splines) and no cycles among them, so the collector walks the
growing heap over and over for nothing: on west_virginia at tol 1e-4 (15,448 patches) 1.4 of 6.5 s (measured
with the collector on and off in the same hour; the peak memory the same, 277 MB). :func:`collector_paused` turns
it off for the duration and back on (if it was on) after; whatever cycles were made meanwhile are collected by
its next runs.
"""

from __future__ import annotations

import gc
from contextlib import contextmanager
from typing import Iterator

__all__ = ["collector_paused"]


@contextmanager
def collector_paused() -> Iterator[None]:
    """Context manager (or decorator): the cyclic garbage collector off inside, its previous state restored."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
