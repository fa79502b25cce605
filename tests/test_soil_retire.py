"""Particles thrown out of the bin are retired for good (soil.step, "Sleeping")."""

from __future__ import annotations

import numpy as np
import pytest

import soil
from soil import layout as L
from soil.bed import Bed
from soil.sim import RETIRE_MARGIN_M


def _sim(pos, vel, threads=1):
    p = soil.get_params("paper_table3", gravity_m_s2=0.0)
    r = np.full(len(pos), p.radius_m)
    bed = Bed.from_particles(p, np.array(pos), r, 1.0, 0.2, velocities_m_s=np.array(vel))
    return soil.SoilSim(bed, walls=("floor",), sleep=True, threads=threads)


@pytest.mark.parametrize("threads", [1, 2])  # the serial and the parallel driver
def test_particle_leaving_the_bin_is_retired_and_frozen(threads):
    # A flies out over the start at 2 m/s; B stays inside the margin, drifting slowly
    sim = _sim([[-RETIRE_MARGIN_M + 0.02, 0.05], [-RETIRE_MARGIN_M + 0.5, 0.05]],
               [[-2.0, 0.0], [-0.05, 0.0]], threads)
    sim.advance(0.05)  # A crosses the margin after 10 ms
    assert sim.n_retired == 1 and sim.retired[0] and not sim.retired[1]
    x_frozen = sim.positions_m[0].copy()
    # frozen within one sleep check (5 substeps) of the crossing
    assert x_frozen[0] < -RETIRE_MARGIN_M
    assert x_frozen[0] > -RETIRE_MARGIN_M - 2.0 * 6 * sim.dt_s
    np.testing.assert_array_equal(sim.velocities_m_s[0], [0.0, 0.0])
    sim.advance(0.05)
    np.testing.assert_array_equal(sim.positions_m[0], x_frozen)  # never integrated again
    assert sim.n_awake == 1


def test_retired_particle_exerts_no_force():
    # A is marked retired by hand inside the bin and B is launched through it: B passes
    # untouched (without the exclusion it would bounce off A as off an immovable obstacle),
    # and once B's motion has rebuilt the pair list A is in no cell
    sim = _sim([[0.5, 0.05], [0.45, 0.05]], [[0.0, 0.0], [2.0, 0.0]])
    sim.Q[0, L.AWAKE] = -1
    sim.cnt[L.C_REFRESH] = 1
    sim.advance(0.04)  # B's centre passes A's at 25 ms
    assert sim.positions_m[1, 0] > 0.5 + 2 * sim.radii_m[0]
    assert sim.velocities_m_s[1, 0] == pytest.approx(2.0, abs=1e-12)
    np.testing.assert_array_equal(sim.positions_m[0], [0.5, 0.05])
    assert sim.cell_idx[0] == -1 and sim.cnt[L.C_NREBUILD] > 1
    assert not np.any(sim.pair_ij[: sim.cnt[L.C_NPAIR]] == 0)


def test_retirement_off_without_sleeping():
    p = soil.get_params("paper_table3", gravity_m_s2=0.0)
    bed = Bed.from_particles(p, np.array([[-RETIRE_MARGIN_M - 0.1, 0.05]]),
                             np.array([p.radius_m]), 1.0, 0.2,
                             velocities_m_s=np.array([[-1.0, 0.0]]))
    sim = soil.SoilSim(bed, walls=("floor",), sleep=False)
    sim.advance(0.01)
    assert sim.n_retired == 0 and sim.velocities_m_s[0, 0] == -1.0


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), "1"])
def test_bad_retire_margin_is_refused(bad):
    p = soil.get_params("paper_table3")
    bed = Bed.from_particles(p, np.array([[0.5, 0.05]]), np.array([p.radius_m]), 1.0, 0.2)
    with pytest.raises(ValueError, match="retire_margin_m"):
        soil.SoilSim(bed, retire_margin_m=bad)


def test_a_retired_particles_bond_stops_acting_and_is_counted_apart():
    """A bonded pair thrown out over the start: the leader retires first and its bond stops
    acting at once (the follower goes on at its own speed, neither pulled back nor along);
    the bond never broke, so it counts as intact, and as retired."""
    p = soil.get_params("paper_table3", gravity_m_s2=0.0)
    r = p.radius_m
    x0 = -RETIRE_MARGIN_M + 0.01
    pos = np.array([[x0, 0.05], [x0 + 2 * r, 0.05]])
    bed = Bed.from_particles(p, pos, np.full(2, r), 1.0, 0.2,
                             velocities_m_s=np.array([[-2.0, 0.0], [-2.0, 0.0]]),
                             bond_ij=np.array([[0, 1]]))
    sim = soil.SoilSim(bed, walls=("floor",), sleep=True)
    assert sim.n_bonds == 1 and sim.n_bonds_retired == 0
    sim.advance(0.008)  # the leader crosses the margin at 5 ms, the follower at 13 ms
    assert sim.retired.tolist() == [True, False]
    assert sim.n_bonds_retired == 1 and sim.n_bonds_intact == 1
    v = sim.velocities_m_s[1].copy()
    sim.advance(0.002)
    # no force on the follower any more: its velocity unchanged to round-off
    np.testing.assert_allclose(sim.velocities_m_s[1], v, rtol=0, atol=1e-12)
    sim.advance(0.01)
    assert sim.n_retired == 2 and sim.n_bonds_retired == 1
    assert sim.bonds_broken_tension + sim.bonds_broken_shear == 0
