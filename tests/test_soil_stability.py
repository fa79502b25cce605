"""The bed's own stable time step (soil.stability): frequency and stability limit."""

from __future__ import annotations

import math

import numpy as np
import pytest

import soil
from soil import layout as L
from soil.stability import BondNetwork, lanczos_max_eigenvalue


@pytest.fixture(scope="module")
def bed(tmp_path_factory):
    d = tmp_path_factory.mktemp("cache")
    return soil.build_bed(soil.get_params("paper_table3"), length_m=0.5, depth_m=0.1, seed=3,
                          directory=d)


def dense_stiffness(sim) -> np.ndarray:
    """Slow reference: K (3N x 3N) assembled bond by bond from the linearised bond law
    (B^T diag(k) B per bond, B the rows of the normal, tangential and bending strains)."""
    P, n = sim.P, sim.n
    K = np.zeros((3 * n, 3 * n))
    for b, (i, j) in enumerate(sim.bond_ij):
        d = P[j, [L.X, L.Y]] - P[i, [L.X, L.Y]]
        dist = math.hypot(*d)
        nx, ny = d / dist
        ai = dist * sim.bond_p[b, L.B_FI]
        aj = dist - ai
        idx = [3 * i, 3 * i + 1, 3 * i + 2, 3 * j, 3 * j + 1, 3 * j + 2]
        rows = np.array([
            [-nx, -ny, 0.0, nx, ny, 0.0],  # normal stretch
            [ny, -nx, -ai, -ny, nx, -aj],  # tangential slip at the contact point
            [0.0, 0.0, -1.0, 0.0, 0.0, 1.0],  # relative rotation
        ])
        k = np.diag(sim._bond_k0[b])
        K[np.ix_(idx, idx)] += rows.T @ k @ rows
    if sim.side.shape[0]:
        for i in range(n):
            K[3 * i, 3 * i] += sim._side_k0[i]
            K[3 * i + 1, 3 * i + 1] += sim._side_k0[i]
    return K


def test_lanczos_finds_the_largest_eigenvalue_of_a_known_spectrum():
    # diagonal operator with a dense top of the spectrum: eigenvalues 1..1000
    lam = np.arange(1.0, 1001.0)
    theta, rho = lanczos_max_eigenvalue(lambda x: lam * x, lam.size, steps=60)
    # the largest Ritz value never exceeds the largest eigenvalue; with the residual bound
    # it covers it (this is what the time step relies on)
    assert theta <= 1000.0 + 1e-9
    assert theta + rho >= 1000.0 - 1e-9
    assert theta == pytest.approx(1000.0, rel=1e-3)  # converged to 0.1 % in 60 steps


@pytest.mark.parametrize("with_side", [False, True])
def test_bond_network_frequency_matches_dense_eigen_solution(bed, with_side):
    side = soil.SideRestraint(strip_width_m=0.1) if with_side else None
    sim = soil.SoilSim(bed, walls=("floor",), sleep=False, side=side)
    K = dense_stiffness(sim)
    minv = np.repeat(sim.P[:, L.IM], 3)
    minv[2::3] = sim.P[:, L.II]
    s = np.sqrt(minv)
    lam = np.linalg.eigvalsh(s[:, None] * K * s[None, :])[-1]
    # the Lanczos estimate is conservative by its residual bound only: 1e-6 relative
    assert sim.omega_bonds_rad_s == pytest.approx(math.sqrt(lam), rel=1e-6)
    assert sim.omega_bonds_rad_s >= math.sqrt(lam) * (1.0 - 1e-9)


def test_two_bonded_particles_axial_frequency():
    # equal particles on a line, normal bond stiffness only (K_s = K_b = 0): the axial
    # mode omega^2 = K_n (1/m_i + 1/m_j) = 2 K_n / m is the only non-zero one
    p = soil.get_params("paper_table3")
    pos = np.array([[0.0, 0.0], [2 * p.radius_m, 0.0]])
    m = 4.0 / 3.0 * math.pi * p.radius_m**3 * p.density_kg_m3
    kn = 1.0e4
    w = BondNetwork(pos, np.full(2, 1 / m), np.full(2, 1 / (0.4 * m * 64e-6)),
                    np.array([[0, 1]]), np.array([[kn, 0.0, 0.0]]),
                    np.array([0.5])).omega_max_rad_s()
    assert w == pytest.approx(math.sqrt(2 * kn / m), rel=1e-9)


def _max_speed_after(bed, dt_s: float, substeps: int = 4000) -> tuple[float, int]:
    """The bed in its bin (gravity, floor and end walls), with undamped bonds and elastic
    contacts, kicked with 1 mm/s random velocities, run at ``dt_s`` bypassing the check."""
    p = bed.params.replace(bond_damping=0.0, restitution_soil=1.0, restitution_steel=1.0)
    b = soil.Bed.from_particles(p, bed.positions_m, bed.radii_m, bed.length_m, bed.depth_m,
                                bond_ij=bed.bond_ij)
    sim = soil.SoilSim(b, sleep=False)
    sim.dt_s = dt_s  # deliberately past the check: this test probes the limit itself
    rng = np.random.default_rng(0)
    sim.P[:, L.VX] += rng.normal(0.0, 1e-3, sim.n)
    sim.P[:, L.VY] += rng.normal(0.0, 1e-3, sim.n)
    sim.advance(substeps * dt_s)
    v = np.hypot(sim.P[:, L.VX], sim.P[:, L.VY])
    return float(v.max()), int(sim.bonds_broken_tension + sim.bonds_broken_shear)


def test_undamped_bed_is_stable_just_below_and_unstable_just_above_2_over_omega(bed):
    sim = soil.SoilSim(bed, walls=(), sleep=False)
    dt_crit = 2.0 / sim.omega_bonds_rad_s
    # 10 % below: the kick's energy stays put (measured: 2.1 mm/s peak from a 1 mm/s kick,
    # no bond broken). Not closer: the settled bed's contact overlaps add Hertz stiffness in
    # parallel with the bonds, which K leaves to the Rayleigh term; at 0.97 x a few bonds
    # break (the production step is at most 0.7 x 2/omega and, in the env, 0.46 x).
    v, broken = _max_speed_after(bed, 0.90 * dt_crit)
    assert broken == 0 and v < 0.005
    # 5 % above: the highest mode grows by |lambda| > 1 per step until bonds break
    # (measured: 59 bonds, 0.32 m/s)
    v, broken = _max_speed_after(bed, 1.05 * dt_crit)
    assert broken > 10 and v > 0.1


def test_a_reset_refused_for_its_step_changes_nothing(bed):
    """SoilSim.reset(variation, rng) with a given step above the new field's stability limit
    raises ValueError and leaves the soil as it was: the field at the particles (the side
    ties' scale), the bond scales and parameters, the step."""
    side = soil.SideRestraint(strip_width_m=0.15)
    dt = soil.SoilSim(bed, dt_s="stable", threads=1, side=side).dt_max_s  # uniform limit
    sim = soil.SoilSim(bed, dt_s=dt, threads=1, side=side)
    refused = 0
    for seed in range(12):
        before = (sim._particle_scale.copy(), sim.bond_scale.copy(), sim.bond_p.copy(),
                  sim.dt_s, sim.side.copy())
        try:
            sim.reset(variation=1.0, rng=seed)
        except ValueError as exc:
            assert "dt_s" in str(exc)
            refused += 1
            after = (sim._particle_scale, sim.bond_scale, sim.bond_p, sim.dt_s, sim.side)
            for x, y in zip(before, after, strict=True):
                np.testing.assert_array_equal(x, y)
    # a field of variation 1 stiffens some bonds above the uniform limit for most seeds
    assert refused > 0
