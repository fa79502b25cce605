"""Where the soil below the knife's reach goes: a diagnostic of one constant DEM episode.

    python -m shovel_env.deep_soil [--forward 0.45] [--shaft 140] [--seed 0]
        [--below-mm 130] [--json] [--env-kwargs key=value ...]

Uniform soil (``soil_variation=0`` unless given). Follows the particles whose bed position
reaches deeper than ``--below-mm`` (their bottom), away from the bin ends (``EDGE_M``), and
reports for those the env counts as tilled (moved one radius or lost half their bonds):
how far they had moved from their bed position (mm; x along the travel, so negative is
backwards, y up) by the end of the control step in which they were first counted, where
they were then relative to the carriage, and what became of them (retired: thrown out of
the bin; still holding half their bonds). docs/soil.md, "Resolution", quotes its default
run.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from shovel_env._io import constant_episode_parser, parse_env_kwargs, print_results

#: Particles whose bed position is this close to either end of the bin are left out (m).
EDGE_M = 0.6


def run(forward_mps: float = 0.45, shaft_rpm: float = 140.0, seed: int = 0,
        below_mm: float = 130.0, env_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the episode; returns the figures (lengths in mm, shares in [0, 1])."""
    import gymnasium as gym

    import shovel_env  # noqa: F401  (registers the env)
    from shovel_env.coupling import LOOSE_BOND_DAMAGE

    if not below_mm > 0:
        raise ValueError(f"below_mm = {below_mm!r} must be > 0")
    kw = {"soil_variation": 0.0, **(env_kwargs or {}), "backend": "dem"}
    env = gym.make("ShovelSoil-v0", **kw)
    u = env.unwrapped
    try:
        env.reset(seed=seed)
        b = u.sim
        x0 = b.bed_xy[:, 0]
        bottom = -(b.bed_xy[:, 1] - b.bed_r)
        sel = (bottom > below_mm * 1e-3) & (x0 > EDGE_M) & (x0 < b.bin_length_m - EDGE_M)
        first = np.zeros(len(x0), dtype=bool)
        disp = np.zeros((len(x0), 2))
        rel = np.zeros(len(x0))
        action = u.setpoints_to_action(forward_mps, shaft_rpm)
        terminated = truncated = False
        while not (terminated or truncated):
            _, _, terminated, truncated, _ = env.step(action)
            dd = b.sim.positions_m - b.bed_xy
            new = sel & b.loosened() & ~first
            first |= new
            disp[new] = dd[new]
            rel[new] = x0[new] - b.link.x_m
        m = first
        nm = int(m.sum())

        def med(v: np.ndarray) -> float:
            return float(np.median(v)) if v.size else float("nan")

        return {
            "forward_mps": forward_mps,
            "shaft_rpm": shaft_rpm,
            "seed": seed,
            "below_mm": below_mm,
            "deep_particles": int(sel.sum()),
            "tilled": nm,
            "first_step_dx_mm_median": med(disp[m, 0]) * 1e3,
            "first_step_dy_mm_median": med(disp[m, 1]) * 1e3,
            "x_minus_carriage_m_q10_q50_q90": [float(np.percentile(rel[m], q)) for q in
                                               (10, 50, 90)] if nm else [],
            "retired_share": float(b.sim.retired[m].mean()) if nm else float("nan"),
            "bonded_share": float((b.sim.bond_damage[m] < LOOSE_BOND_DAMAGE).mean())
            if nm else float("nan"),
            "terminated": bool(terminated),
        }
    finally:
        env.close()


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = constant_episode_parser("python -m shovel_env.deep_soil", __doc__.split("\n")[0])
    ap.add_argument("--below-mm", type=float, default=130.0,
                    help="follow particles whose bed bottom is deeper than this (mm)")
    args = ap.parse_args(argv)
    kw = parse_env_kwargs(ap, args.env_kwargs)
    print_results(run(args.forward, args.shaft, args.seed, args.below_mm, kw), args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
