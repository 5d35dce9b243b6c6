"""The cyclic garbage collector's pause (thbcad.collector): off inside, its previous state restored after,
also when the body raises."""

from __future__ import annotations

import gc

import pytest

from thbcad.collector import collector_paused


@pytest.mark.parametrize("enabled", [True, False])
def test_the_collector_is_off_inside_and_as_it_was_after(enabled):
    was = gc.isenabled()
    try:
        gc.enable() if enabled else gc.disable()
        with collector_paused():
            assert not gc.isenabled()
        assert gc.isenabled() == enabled
        with pytest.raises(ValueError), collector_paused():
            raise ValueError("inside")
        assert gc.isenabled() == enabled
    finally:
        gc.enable() if was else gc.disable()


def test_a_split_face_leaves_the_collector_on():
    import numpy as np

    import thbcad

    angles = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
    star = np.column_stack([np.cos(angles), np.sin(angles)]) * np.where(np.arange(24) % 2, 0.5, 1.0)[:, None]
    assert gc.isenabled()
    result = thbcad.parameterize(star, tol=1e-3)
    assert getattr(result, "is_multipatch", False) and gc.isenabled()
