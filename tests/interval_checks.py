"""A check shared by the plane and the 3-D soil tests."""

from __future__ import annotations

import numpy as np
import pytest


def check_float32_interval_is_a_float(sim, kernel) -> None:
    """After one float advance of 1 ms, three float32 intervals of 2 ms compile no second
    signature of ``kernel`` (a 20 s compile) and keep ``sim.time_s`` a float, with no
    float32 round-off."""
    sim.advance(1e-3)
    before = len(kernel.signatures)
    for _ in range(3):
        sim.advance(np.float32(2e-3))
    assert len(kernel.signatures) == before
    assert type(sim.time_s) is float
    # 1e-12 s: float64 sums of four intervals, against float32's ~1e-10 relative error
    assert sim.time_s == pytest.approx(1e-3 + 3 * float(np.float32(2e-3)), abs=1e-12)
