"""The virtual laboratory commands: JSON structure (quick) and the calibration (slow)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import soil
from soil.calibrate import direct_shear


def run_cmd(*args):
    out = subprocess.run([sys.executable, "-m", "soil.calibrate", *args, "--json"],
                         capture_output=True, text=True, check=True, timeout=600)
    lines = [ln for ln in out.stdout.splitlines() if ln.strip()]
    assert len(lines) == 1  # exactly one JSON object on stdout, progress on stderr
    return json.loads(lines[0])


def test_direct_shear_json_structure():
    r = run_cmd("direct-shear", "--quick", "--seeds", "1")
    for k in ("cohesion_kPa", "friction_angle_deg", "normal_stress_kPa", "peak_shear_kPa"):
        assert k in r
    assert len(r["normal_stress_kPa"]) == len(r["peak_shear_kPa"]) == 2
    # the servo holds the platen near the set normal stresses (quick run: 25 %)
    assert r["normal_stress_kPa"][0] == pytest.approx(100.0, rel=0.25)
    assert r["normal_stress_kPa"][1] == pytest.approx(400.0, rel=0.25)
    assert all(t > 0 for t in r["peak_shear_kPa"])


def test_direct_shear_takes_normal_stresses(capsys):
    """--normal-stress-kPa sets the stresses (a low-stress test of the env's soil); fewer
    than two different values, a value out of (0, 1000] kPa, or another test, is refused."""
    from soil.calibrate import main

    r = run_cmd("direct-shear", "--quick", "--seeds", "1", "--params", "paper_table3",
                "--normal-stress-kPa", "20", "40")
    assert r["target_normal_stress_kPa"] == [20.0, 40.0]
    # the servo holds the platen near the set stresses (quick run: 25 %)
    assert r["normal_stress_kPa"] == pytest.approx([20.0, 40.0], rel=0.25)
    for bad in (["--normal-stress-kPa", "20"], ["--normal-stress-kPa", "20", "20"],
                ["--normal-stress-kPa", "0", "20"], ["--normal-stress-kPa", "20", "nan"],
                ["--normal-stress-kPa", "20", "2000"]):
        with pytest.raises(SystemExit):
            main(["direct-shear", "--quick", *bad])
        assert "--normal-stress-kPa" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["ucs", "--quick", "--normal-stress-kPa", "20", "40"])
    assert "direct-shear test only" in capsys.readouterr().err


def test_ucs_and_repose_json_structure():
    u = run_cmd("ucs", "--quick")
    assert {"peak_stress_kPa", "strain_at_peak"} <= set(u) and u["peak_stress_kPa"] >= 0
    rp = run_cmd("repose", "--quick", "--params", "paper_table3")
    assert "angle_deg" in rp and rp["params"] == "paper_table3"


def test_quick_ucs_takes_the_strain_limit():
    """--max-strain sets where the quick test stops too (it was ignored with --quick): the
    run stops there, so the peak is found at or before it (the strain of the last step)."""
    r = run_cmd("ucs", "--quick", "--max-strain", "0.004")
    assert r["max_strain"] == 0.004
    assert 0.0 < r["strain_at_peak"] <= 0.004 * (1 + 1e-9)
    assert run_cmd("ucs", "--quick")["max_strain"] == 0.01


def test_param_overrides_and_max_strain_are_checked(capsys):
    """--param FIELD=NUMBER changes the set (the bond strength halves the quick sample's
    peak stress no further than to zero, and a field that does not exist, a value that is
    not a number, or a strain limit out of (0, 0.5] is refused naming the argument)."""
    from soil.calibrate import main

    base = run_cmd("ucs", "--quick", "--params", "paper_table3")
    weak = run_cmd("ucs", "--quick", "--params", "paper_table3", "--param",
                   "bond_kn_Pa_m=2.04e7")
    assert weak["peak_stress_kPa"] < base["peak_stress_kPa"]  # softer bonds, less stress
    for bad, word in ((["--param", "no_such_field=1"], "no_such_field"),
                      (["--param", "bond_kn_Pa_m=stiff"], "bond_kn_Pa_m=stiff"),
                      (["--max-strain", "0.9"], "--max-strain")):
        with pytest.raises(SystemExit):
            main(["ucs", "--quick", *bad])
        assert word in capsys.readouterr().err
    with pytest.raises(SystemExit):  # a strain limit for a test that has none
        main(["repose", "--quick", "--max-strain", "0.05"])
    assert "--max-strain applies to the ucs test only" in capsys.readouterr().err


def test_restitution_command_default_and_stable_steps():
    d = run_cmd("restitution", "--quick", "--params", "paper_table3")
    s = run_cmd("restitution", "--quick", "--params", "paper_table3", "--dt-s", "stable")
    p = soil.get_params("paper_table3")
    assert d["dt_s"] == pytest.approx(p.stable_dt_s(), rel=1e-12)
    assert s["dt_s"] == pytest.approx(0.2 * p.rayleigh_time_s(), rel=1e-12)  # bondless pair
    for r in (d, s):
        assert r["speeds_m_s"] == [1.0] and r["phases"] == 2
        for k in ("soil_soil", "soil_steel"):
            row = r[k][0]
            assert row["min"] <= row["mean"] <= row["max"]
            # an O(dt) error of a few per cent at these steps (docs/soil.md, "Time step")
            assert abs(row["mean"]) < 0.12
    with pytest.raises(subprocess.CalledProcessError):
        run_cmd("restitution", "--quick", "--dt-s", "fast")


@pytest.mark.slow
def test_calibrated_direct_shear_matches_paper():
    r = direct_shear(soil.get_params("sandy_clay_loam"), seeds=tuple(range(6)))
    # targets from the issue: cohesion within 15 % of 24.41 kPa, phi within 3 deg of 31.62
    assert r["cohesion_kPa"] == pytest.approx(24.41, rel=0.15)
    assert r["friction_angle_deg"] == pytest.approx(31.62, abs=3.0)
