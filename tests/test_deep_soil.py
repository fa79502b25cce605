"""The deep-soil diagnostic (shovel_env.deep_soil) on a short bin."""

from __future__ import annotations

import json
import math

import pytest

from shovel_env import deep_soil


def test_deep_soil_reports_the_tilled_deep_particles(capsys):
    deep_soil.main(["--json", "--below-mm", "110", "--env-kwargs", "bin_length_m=1.5"])
    res = json.loads(capsys.readouterr().out)
    assert res["terminated"]
    assert 0 < res["tilled"] <= res["deep_particles"]
    # a tilled particle has left its bed place or lost bonds: the median displacement of the
    # first step is finite, the shares are shares
    assert math.isfinite(res["first_step_dx_mm_median"])
    assert 0.0 <= res["retired_share"] <= 1.0 and 0.0 <= res["bonded_share"] <= 1.0
    q10, q50, q90 = res["x_minus_carriage_m_q10_q50_q90"]
    assert q10 <= q50 <= q90
    # counted while the knife was over them: within the knife's reach of the carriage (m)
    assert -1.0 < q50 < 1.0


def test_deep_soil_refuses_a_non_positive_depth():
    with pytest.raises(ValueError, match="below_mm"):
        deep_soil.run(below_mm=0.0, env_kwargs={"bin_length_m": 1.0})
