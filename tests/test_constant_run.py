"""The constant-speed whole-bin command (shovel_env.constant_run) on a short bin."""

from __future__ import annotations

import json
import math

import pytest

from shovel_env import constant_run


def test_constant_run_reports_a_tilled_short_bin(capsys):
    constant_run.main(["--json", "--env-kwargs", "bin_length_m=1.0"])
    res = json.loads(capsys.readouterr().out)
    assert res["terminated"] and res["soil_params"] == "paper_table3"
    assert res["side_restraint"]["floor_bond"] is True
    assert res["columns"] == 20  # 1.0 m less 0.4 m at each end... of 10 mm columns: 0.2 m
    # tilled: deeper than half the 100 mm working depth, never below the 200 mm floor
    # plus one particle diameter
    assert 50.0 < res["depth_mean_mm"] <= 216.0
    # pitch: 0.45 m/s * 60 / 140 r/min = 192.9 mm, the drive's set speeds reached (1 %)
    assert res["pitch_mm"] == pytest.approx(0.45 * 60 / 140 * 1e3, rel=0.01)
    assert all(math.isfinite(res[k]) for k in ("torque_step_peak_max_Nm", "wall_s_per_sim_s"))


def test_constant_run_refuses_a_malformed_env_kwarg():
    with pytest.raises(SystemExit):
        constant_run.main(["--env-kwargs", "bin_length_m"])


def test_constant_run_scales_the_particles_and_the_loosening_threshold(capsys):
    """--radius-mm builds the bed of the set with that mean radius; a loosening threshold
    larger than any displacement but a bonds-lost criterion leaves the depth no deeper than
    the default threshold (one radius) gives on the same run."""
    args = ["--json", "--radius-mm", "6", "--env-kwargs", "bin_length_m=1.0"]
    constant_run.main(args)
    base = json.loads(capsys.readouterr().out)
    assert base["radius_mm"] == pytest.approx(6.0)
    constant_run.main(args + ["loose_displacement_m=0.05"])
    strict = json.loads(capsys.readouterr().out)
    assert strict["depth_mean_mm"] <= base["depth_mean_mm"]
    assert strict["bonds_broken"] == base["bonds_broken"]  # a measure only: same physics


def test_bad_loosening_threshold_is_refused():
    import gymnasium as gym

    import shovel_env  # noqa: F401

    with pytest.raises(ValueError, match="loose_displacement_m"):
        gym.make("ShovelSoil-v0", bin_length_m=1.0, loose_displacement_m=-1.0)


def test_constant_run_overrides_soil_fields(capsys):
    """--param replaces fields of the soil set (validated); a stronger bond is used as
    given, an unknown field or a bad value is a usage error."""
    constant_run.main(["--json", "--param", "bond_sigma_Pa=2.45e5", "--env-kwargs",
                       "bin_length_m=1.0"])
    res = json.loads(capsys.readouterr().out)
    assert res["bond_sigma_Pa"] == 2.45e5 and res["bond_tau_Pa"] == pytest.approx(8.64e4)
    for bad in ("no_such_field=1", "bond_sigma_Pa=-1"):
        with pytest.raises(SystemExit):
            constant_run.main(["--param", bad, "--env-kwargs", "bin_length_m=1.0"])
