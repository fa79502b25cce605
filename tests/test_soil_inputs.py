"""Bad input raises ValueError naming the argument; the bed template cache is robust."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

import soil
from soil.bed import Bed, template_path


@pytest.mark.parametrize(
    "field, value",
    [
        ("radius_m", 0.0),
        ("radius_m", -0.008),
        ("density_kg_m3", 0.0),
        ("density_kg_m3", -1.0),
        ("friction_soil", -0.1),
        ("friction_steel", 2.5),
        ("rolling_soil", 3.0),
        ("shear_modulus_Pa", float("nan")),
        ("restitution_soil", 0.0),
    ],
)
def test_bad_params_raise_naming_field(field, value):
    with pytest.raises(ValueError, match=field):
        soil.get_params("sandy_clay_loam", **{field: value})


def test_bonding_radius_below_radius():
    with pytest.raises(ValueError, match="bonding_radius_m"):
        soil.get_params("paper_table3", bonding_radius_m=0.007)


def test_unknown_set():
    with pytest.raises(ValueError, match="name"):
        soil.get_params("clay")


def test_unknown_field_lists_the_fields():
    with pytest.raises(ValueError, match="nosuch.*radius_m"):
        soil.get_params("paper_table3", nosuch=1.0)


def test_numpy_scalars_accepted_bools_refused():
    p = soil.get_params("paper_table3", radius_m=np.float32(0.008), bonding_radius_m=0.00856)
    assert type(p.radius_m) is float  # stored as a float: the template key is JSON
    assert p.key() == soil.get_params("paper_table3", radius_m=float(np.float32(0.008)),
                                      bonding_radius_m=0.00856).key()
    with pytest.raises(ValueError, match="radius_m"):
        soil.get_params("paper_table3", radius_m=True, bonding_radius_m=2.0)
    side = soil.SideRestraint(strip_width_m=np.float32(0.15))
    assert type(side.strip_width_m) is float
    for bad in (dict(strip_width_m=True), dict(strip_width_m=0.15, friction_angle_deg=60.0)):
        with pytest.raises(ValueError, match="SideRestraint"):
            soil.SideRestraint(**bad)


@pytest.mark.parametrize("seed", [-1, 1.5, True, "0"])
def test_bad_bed_seed(seed, tmp_path):
    with pytest.raises(ValueError, match="seed"):
        soil.build_bed(soil.get_params(), length_m=0.3, depth_m=0.08, seed=seed,
                       directory=tmp_path)


@pytest.fixture(scope="module")
def small_bed(tmp_path_factory):
    d = tmp_path_factory.mktemp("cache")
    return soil.build_bed(soil.get_params(), length_m=0.3, depth_m=0.08, seed=1, directory=d)


def test_stable_dt_scale_checked(small_bed):
    sim = soil.SoilSim(small_bed)
    for bad in (math.nan, 0.5, -1.0):
        with pytest.raises(ValueError, match="stiffness_scale"):
            sim.stable_dt_s(bad)
    # bonds 100 times stiffer: the bond term, not the Rayleigh one, sets the limit
    assert sim.stable_dt_s(np.float32(100.0)) < sim.stable_dt_s(1.0)
    with pytest.raises(ValueError, match="variation"):
        soil.SoilSim(small_bed, variation="0.1")


def test_dt_above_stable_raises(small_bed):
    sim = soil.SoilSim(small_bed)
    # the default is the a priori step, inside this bed's own stability limit
    assert sim.dt_s == small_bed.params.stable_dt_s() <= sim.dt_max_s == sim.stable_dt_s()
    dt = sim.dt_max_s
    soil.SoilSim(small_bed, dt_s=dt)  # the stability limit itself is accepted
    with pytest.raises(ValueError, match="dt_s"):
        soil.SoilSim(small_bed, dt_s=1.01 * dt)
    with pytest.raises(ValueError, match="dt_s"):
        soil.SoilSim(small_bed, dt_s=-1e-5)


def test_nan_pose_raises(small_bed):
    tool = soil.Tool(points_local_m=[[0, 0], [0, -0.05]], width_m=[0.1])
    sim = soil.SoilSim(small_bed, tools=[tool])
    with pytest.raises(ValueError, match="poses"):
        sim.advance(0.001, np.array([[np.nan, 0.0, 0.0]]), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="velocities"):
        sim.advance(0.001, np.zeros((1, 3)), np.array([[0.0, np.inf, 0.0]]))
    with pytest.raises(ValueError, match="poses"):
        sim.advance(0.001, np.zeros((2, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="duration_s"):
        sim.advance(0.0, np.zeros((1, 3)), np.zeros((1, 3)))


def test_bad_tool_and_bed_inputs(small_bed):
    with pytest.raises(ValueError, match="width_m"):
        soil.Tool(points_local_m=[[0, 0], [0, -0.05]], width_m=[0.0])
    with pytest.raises(ValueError, match="points_local_m"):
        soil.Tool(points_local_m=[[0, 0]], width_m=[])
    # a zero-length segment (a repeated point) would make a vertex of three segments
    with pytest.raises(ValueError, match="points 1 and 2 coincide"):
        soil.Tool(points_local_m=[[0, 0], [0, -0.05], [0, -0.05], [0.01, -0.1]],
                  width_m=[0.1, 0.1, 0.1])
    with pytest.raises(ValueError, match="radii_m"):
        Bed.from_particles(small_bed.params, np.zeros((1, 2)), np.array([-1.0]), 1.0, 1.0)
    with pytest.raises(ValueError, match="length_m"):
        soil.build_bed(soil.get_params(), length_m=-1.0)
    with pytest.raises(ValueError, match="variation"):
        soil.SoilSim(small_bed, variation=-0.1)
    with pytest.raises(ValueError, match="rng"):
        soil.SoilSim(small_bed, variation=0.2, rng=None)
    with pytest.raises(ValueError, match="rng"):
        soil.SoilSim(small_bed, variation=0.2, rng="x")
    with pytest.raises(ValueError, match="bed"):
        soil.SoilSim(None)
    with pytest.raises(ValueError, match="thickness_m"):
        soil.Tool(points_local_m=[[0, 0], [0, -0.05]], width_m=[0.1], thickness_m="x")


def test_cache_hit_and_corrupted_template_rebuilt(tmp_path):
    p = soil.get_params()
    a = soil.build_bed(p, length_m=0.25, depth_m=0.07, seed=2, directory=tmp_path)
    assert not a.from_cache
    path = template_path(a.key, tmp_path)
    assert path.exists() and not list(tmp_path.glob("*.tmp"))  # atomic: no leftovers
    b = soil.build_bed(p, length_m=0.25, depth_m=0.07, seed=2, directory=tmp_path)
    assert b.from_cache
    np.testing.assert_array_equal(a.positions_m, b.positions_m)
    np.testing.assert_array_equal(a.bond_ij, b.bond_ij)
    # truncated file: rebuilt, not used
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    c = soil.build_bed(p, length_m=0.25, depth_m=0.07, seed=2, directory=tmp_path)
    assert not c.from_cache
    np.testing.assert_array_equal(a.positions_m, c.positions_m)
    assert soil.build_bed(p, length_m=0.25, depth_m=0.07, seed=2, directory=tmp_path).from_cache
    # a template whose stored key does not match (e.g. copied over): rebuilt
    other = soil.build_bed(p, length_m=0.25, depth_m=0.07, seed=3, directory=tmp_path)
    os.replace(template_path(other.key, tmp_path), path)
    d = soil.build_bed(p, length_m=0.25, depth_m=0.07, seed=2, directory=tmp_path)
    assert not d.from_cache
    np.testing.assert_array_equal(a.positions_m, d.positions_m)
    # garbage bytes: rebuilt
    path.write_bytes(b"not a zip file at all")
    assert not soil.build_bed(p, length_m=0.25, depth_m=0.07, seed=2, directory=tmp_path).from_cache


def test_cache_dir_env(monkeypatch, tmp_path):
    monkeypatch.setenv("SHOVEL_SOIL_CACHE", str(tmp_path / "x"))
    assert soil.cache_dir() == tmp_path / "x"


def test_reset_with_new_variation_equals_fresh_construction():
    bed = soil.build_bed(soil.get_params(), length_m=0.3, depth_m=0.08, seed=5)
    tool = soil.Tool(points_local_m=[[0, 0], [0, -0.06]], width_m=[0.1])
    fresh = soil.SoilSim(bed, tools=[tool], variation=0.3, rng=7, threads=1)
    reused = soil.SoilSim(bed, tools=[tool], threads=1)
    pose, vel = np.array([[0.05, 0.02, 0.0]]), np.array([[1.0, -0.3, 0.5]])
    for _ in range(5):
        reused.advance(0.001, pose, vel)
    reused.reset(variation=0.3, rng=7)
    assert reused.dt_s == fresh.dt_s and reused.dt_s < soil.SoilSim(bed).dt_s
    np.testing.assert_array_equal(reused.bond_p, fresh.bond_p)
    for sim in (fresh, reused):
        p = pose.copy()
        for _ in range(20):
            sim.advance(0.001, p, vel)
            p = p + vel * 0.001
    np.testing.assert_array_equal(reused.positions_m, fresh.positions_m)
    np.testing.assert_array_equal(reused.bond_status, fresh.bond_status)
    reused.reset(variation=0.0)  # back to the uniform soil
    np.testing.assert_array_equal(reused.bond_p, soil.SoilSim(bed).bond_p)
    reused.reset()  # keeps the current field
    np.testing.assert_array_equal(reused.bond_scale, np.ones(bed.n_bonds))
    with pytest.raises(ValueError, match="rng"):
        reused.reset(variation=0.2)


def test_stiffer_bonds_need_a_smaller_step():
    # Table 3 with side ties: the bond term (2/omega x 0.7 x 0.744) is just above the
    # Rayleigh term, so a field that stiffens the bonds x4 halves it and sets the step
    bed = soil.build_bed(soil.get_params("paper_table3"), length_m=0.3, depth_m=0.08, seed=5)
    side = soil.SideRestraint(strip_width_m=0.1)
    sim = soil.SoilSim(bed, side=side)
    z = side.damping_ratio
    bond_term = 0.7 * 2.0 / sim.omega_bonds_rad_s * (math.sqrt(1 + z * z) - z)
    rayleigh = 0.2 * bed.params.rayleigh_time_s()
    assert sim.dt_max_s == pytest.approx(min(rayleigh, bond_term), rel=1e-12)
    assert sim.stable_dt_s(4.0) == pytest.approx(bond_term / 2.0, rel=1e-12)
    fixed = soil.SoilSim(bed, dt_s=sim.dt_max_s, side=side)
    with pytest.raises(ValueError, match="dt_s"):
        fixed._apply_scale(np.full(bed.n_bonds, 4.0))  # what a stiff variation field does


def test_float32_duration_keeps_one_kernel_signature_and_a_float_clock(small_bed):
    """A numpy float32 interval is taken as a float: no second compiled signature of the
    kernel (a 20 s compile) and no float32 round-off in ``time_s``."""
    from interval_checks import check_float32_interval_is_a_float

    from soil.step import advance_kernel

    check_float32_interval_is_a_float(soil.SoilSim(small_bed), advance_kernel)


def test_a_blown_up_state_is_refused_until_reset():
    """A non-finite spin on a particle in free flight (no contact passes it on to a position)
    stops the run with RuntimeError, as the kick checks the spin too; advancing again is
    refused until reset() restores a state."""
    from soil import layout as L

    p = soil.get_params()
    bed = Bed.from_particles(p, np.array([[0.5, -0.3]]), np.array([p.radius_m]), 1.0, 0.5,
                             velocities_m_s=np.array([[0.0, -0.1]]))
    sim = soil.SoilSim(bed, sleep=False)
    sim.P[0, L.W] = np.nan
    with pytest.raises(RuntimeError, match="non-finite"):
        sim.advance(1e-3)
    with pytest.raises(RuntimeError, match="reset"):
        sim.advance(1e-3)
    sim.reset()
    sim.advance(1e-3)
    assert np.isfinite(sim.omega_rad_s).all() and np.isfinite(sim.positions_m).all()
