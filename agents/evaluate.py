"""Evaluate policies on ShovelSoil-v0, every one on the same seeds.

    python -m agents.evaluate --model runs/ppo/model.zip --episodes 10 --json out.json \
        [--backend dem] [--env-kwargs key=value ...] [--seed 1000] [--plots DIR] \
        [--jobs 2] [--only PPO "regression optimum" ...]

Reports per policy: mean return with a 95 % confidence interval (Student t over
episodes), mean and peak shaft torque and bending moment, time to till the bin, tilled
depth and bite pitch. Policies: the PPO model (if given, with the ``vecnormalize.pkl``
beside it), the paper's regression optimum and field points as constants, the best
constant of a sweep CSV (``--sweep-csv``, from ``python -m agents.sweep``), the load
feedback controller and random actions. ``--only`` keeps the policies whose names contain
one of the given strings; ``--jobs N`` runs the episodes in N worker processes (one numba
thread each; the results are the same as with one job: each episode is seeded).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import shovel_env  # noqa: F401  (registers the env)
from agents.policies import (
    ConstantPolicy,
    LoadFeedbackPolicy,
    RandomPolicy,
    SB3Policy,
    paper_baselines,
)
from shovel_env._io import (
    check_output_path,
    finite_float,
    int_at_least,
    parse_env_kwargs,
    save_figure,
    write_json,
)
from shovel_env._pool import pool_map

#: Held-out evaluation seeds start here (training uses seeds below 10 000).
EVAL_SEED0 = 1_000_000


def run_episode(env: gym.Env, policy: Any, seed: int, record: bool = False) -> dict[str, Any]:
    """One episode; returns its summary (and per-step traces when ``record``).

    ``terms`` holds the return split by reward term: the sum over the episode of each
    ``info["reward_<name>"]``, keyed by ``<name>`` (they add up to ``return``)."""
    policy.reset(seed)
    obs, info = env.reset(seed=seed)
    total = 0.0
    terms: dict[str, float] = {}
    torque, bending, depth, steps = [], [], [], 0
    trace: dict[str, list] = {k: [] for k in ("t", "forward", "shaft", "torque", "bending")}
    terminated = truncated = False
    while not (terminated or truncated):
        obs, r, terminated, truncated, info = env.step(policy(obs, env))
        total += r
        steps += 1
        for k, v in info.items():
            if k.startswith("reward_"):
                name = k.removeprefix("reward_")
                terms[name] = terms.get(name, 0.0) + float(v)
        torque.append((info["shaft_torque_Nm"], info["shaft_torque_peak_Nm"]))
        bending.append((info["bending_moment_Nm"], info["bending_moment_peak_Nm"]))
        if info["depth_mm"] > 0:
            depth.append(info["depth_mm"])
        if record:
            trace["t"].append(info["sim_time_s"])
            trace["forward"].append(info["forward_speed_mps"])
            trace["shaft"].append(info["shaft_speed_rpm"])
            trace["torque"].append(info["shaft_torque_peak_Nm"])
            trace["bending"].append(info["bending_moment_peak_Nm"])
    t = np.array(torque)
    m = np.array(bending)
    out = {
        "return": total,
        "terminated": bool(terminated),
        "time_s": info["sim_time_s"],
        "steps": steps,
        "torque_mean_Nm": float(t[:, 0].mean()),
        "torque_peak_Nm": float(t[:, 1].max()),
        "bending_mean_Nm": float(m[:, 0].mean()),
        "bending_peak_Nm": float(m[:, 1].max()),
        "depth_mm": float(np.mean(depth)) if depth else 0.0,
        "pitch_mm": float(info["pitch_mm"]),
        "terms": terms,
    }
    if record:
        out["trace"] = trace
    return out


def _t95(n: int) -> float:
    """Two-sided 95 % Student t quantile for n - 1 degrees of freedom."""
    table = {
        1: 12.706,
        2: 4.303,
        3: 3.182,
        4: 2.776,
        5: 2.571,
        6: 2.447,
        7: 2.365,
        8: 2.306,
        9: 2.262,
        10: 2.228,
        12: 2.179,
        15: 2.131,
        20: 2.086,
        30: 2.042,
    }
    dof = max(n - 1, 1)
    keys = sorted(table)
    for k in keys:
        if dof <= k:
            return table[k]
    return 1.96


def summarise(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean and 95 % interval of the return, means of the other figures and of the return's
    terms (``return_terms``, by reward term name, when the episodes carry them)."""
    r = np.array([e["return"] for e in episodes])
    half = _t95(len(r)) * r.std(ddof=1) / math.sqrt(len(r)) if len(r) > 1 else float("nan")
    keys = (
        "time_s",
        "torque_mean_Nm",
        "torque_peak_Nm",
        "bending_mean_Nm",
        "bending_peak_Nm",
        "depth_mm",
        "pitch_mm",
    )
    out = {
        "return_mean": float(r.mean()),
        "return_ci95": [float(r.mean() - half), float(r.mean() + half)],
        "episodes": len(r),
        "finished": int(sum(e["terminated"] for e in episodes)),
    }
    for k in keys:
        out[k] = float(np.mean([e[k] for e in episodes]))
    if all("terms" in e for e in episodes):
        names = sorted({n for e in episodes for n in e["terms"]})
        out["return_terms"] = {
            n: float(np.mean([e["terms"].get(n, 0.0) for e in episodes])) for n in names
        }
    return out


def evaluate(
    policies: list[Any],
    env_kwargs: dict[str, Any],
    episodes: int,
    seed0: int = EVAL_SEED0,
    progress: bool = True,
) -> dict[str, dict[str, Any]]:
    """Every policy on the seeds ``seed0 .. seed0 + episodes - 1``; returns summaries."""
    env = gym.make("ShovelSoil-v0", **env_kwargs)
    results = {}
    for pol in policies:
        eps = []
        for k in range(episodes):
            eps.append(run_episode(env, pol, seed0 + k))
            if progress:
                print(
                    f"  {pol.name}: episode {k + 1}/{episodes} return {eps[-1]['return']:.2f}",
                    file=sys.stderr,
                )
        results[pol.name] = summarise(eps)
    env.close()
    return results


def format_table(results: dict[str, dict[str, Any]]) -> str:
    """A plain-text comparison table."""
    head = (
        f"{'policy':42s} {'return (95% CI)':>26s} {'T mean':>7s} {'T peak':>7s} "
        f"{'M mean':>7s} {'M peak':>7s} {'time s':>7s} {'depth':>6s} {'pitch':>6s}"
    )
    lines = [head, "-" * len(head)]
    for name, s in sorted(results.items(), key=lambda kv: -kv[1]["return_mean"]):
        lo, hi = s["return_ci95"]
        lines.append(
            f"{name[:42]:42s} {s['return_mean']:8.2f} [{lo:7.2f}, {hi:7.2f}] "
            f"{s['torque_mean_Nm']:7.1f} {s['torque_peak_Nm']:7.1f} {s['bending_mean_Nm']:7.1f} "
            f"{s['bending_peak_Nm']:7.1f} {s['time_s']:7.1f} {s['depth_mm']:6.1f} "
            f"{s['pitch_mm']:6.1f}"
        )
    names = sorted({n for s in results.values() for n in s.get("return_terms", {})})
    if names:
        head = f"{'mean return by reward term':42s} " + " ".join(f"{n:>9s}" for n in names)
        lines += ["", head, "-" * len(head)]
        for name, s in sorted(results.items(), key=lambda kv: -kv[1]["return_mean"]):
            rt = s.get("return_terms", {})
            lines.append(
                f"{name[:42]:42s} " + " ".join(f"{rt.get(n, float('nan')):9.2f}" for n in names)
            )
    return "\n".join(lines)


def best_constant_from_csv(path: str | Path) -> ConstantPolicy | None:
    """The best constant policy of a sweep CSV (columns forward_mps, shaft_rpm, return_mean)."""
    import csv

    p = Path(path)
    if not p.exists():
        return None
    with open(p, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return None
    best = max(rows, key=lambda r: float(r["return_mean"]))
    return ConstantPolicy(
        float(best["forward_mps"]),
        float(best["shaft_rpm"]),
        name=f"best constant {float(best['forward_mps']):.2f} m/s "
        f"{float(best['shaft_rpm']):.0f} r/min",
    )


def plot_episode(env_kwargs: dict[str, Any], policies: list[Any], seed: int, path: Path) -> Path:
    """Speeds and loads of one episode for each policy, side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    env = gym.make("ShovelSoil-v0", **env_kwargs)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for pol in policies:
        tr = run_episode(env, pol, seed, record=True)["trace"]
        axes[0].plot(tr["t"], tr["forward"], label=pol.name)
        axes[1].plot(tr["t"], tr["shaft"], label=pol.name)
        axes[2].plot(tr["t"], tr["torque"], label=f"{pol.name}: torque")
        axes[2].plot(tr["t"], tr["bending"], ls="--", label=f"{pol.name}: bending")
    axes[0].set_ylabel("forward speed (m/s)")
    axes[1].set_ylabel("shaft speed (r/min)")
    axes[2].set_ylabel("peak load per step (N m)")
    axes[2].set_xlabel("time (s)")
    for ax in axes:
        ax.legend(fontsize=7)
    fig.tight_layout()
    out = save_figure(fig, path, dpi=110)
    plt.close(fig)
    env.close()
    return out


def plot_learning_curve(eval_log_dir: str | Path, path: Path) -> Path | None:
    """Mean evaluation return against training steps, from EvalCallback's evaluations.npz."""
    f = Path(eval_log_dir) / "evaluations.npz"
    if not f.exists():
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.load(f)
    steps, res = data["timesteps"], data["results"]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(steps, res.mean(axis=1), "-o", label="held-out seeds, mean return")
    ax.fill_between(steps, res.min(axis=1), res.max(axis=1), alpha=0.2, label="min-max")
    ax.set_xlabel("training steps")
    ax.set_ylabel("episode return")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out = save_figure(fig, path, dpi=110)
    plt.close(fig)
    return out


def _episode_task(task: tuple) -> tuple[str, int, dict[str, Any]]:
    """Worker: one episode of the named default policy (policies are rebuilt here: a
    loaded SB3 model does not travel between processes)."""
    model, sweep_csv, name, env_kwargs, seed, constants = task
    pol = next(p for p in default_policies(model, sweep_csv, constants) if p.name == name)
    env = gym.make("ShovelSoil-v0", **env_kwargs)
    try:
        return name, seed, run_episode(env, pol, seed)
    finally:
        env.close()


def evaluate_parallel(
    model: str | None,
    sweep_csv: str | None,
    names: list[str],
    env_kwargs: dict[str, Any],
    episodes: int,
    seed0: int = EVAL_SEED0,
    jobs: int = 2,
    constants: list[tuple[float, float]] | None = None,
) -> dict[str, dict[str, Any]]:
    """:func:`evaluate` of the named :func:`default_policies` (with the extra ``constants``)
    in ``jobs`` processes.

    Every (policy, seed) episode is an independent task; the summaries equal those of a
    serial run (episodes are deterministic given the seed).
    """
    cs = [(float(v), float(n)) for v, n in constants or []]
    tasks = [(model, sweep_csv, n, env_kwargs, seed0 + k, cs) for k in range(episodes)
             for n in names]
    eps: dict[str, dict[int, dict]] = {n: {} for n in names}
    for name, seed, ep in pool_map(_episode_task, tasks, jobs):
        eps[name][seed] = ep
        print(f"  {name}: seed {seed} return {ep['return']:.2f}", file=sys.stderr)
    return {n: summarise([eps[n][s] for s in sorted(eps[n])]) for n in names}


def default_policies(model: str | None, sweep_csv: str | None,
                     constants: list[tuple[float, float]] | None = None) -> list[Any]:
    """PPO (if a model is given), the paper's constants, the sweep's best, feedback, random,
    and a :class:`ConstantPolicy` for each (forward m/s, shaft r/min) of ``constants``
    (named ``constant V m/s N r/min``)."""
    pols: list[Any] = []
    if model:
        vn = Path(model).with_name("vecnormalize.pkl")
        pols.append(SB3Policy(model, vn if vn.exists() else None))
    pols.extend(paper_baselines())
    if sweep_csv:
        best = best_constant_from_csv(sweep_csv)
        if best is not None:
            pols.append(best)
    pols.append(LoadFeedbackPolicy())
    pols.append(RandomPolicy())
    pols.extend(ConstantPolicy(v, n) for v, n in constants or [])
    return pols


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description="evaluate policies on ShovelSoil-v0")
    ap.add_argument("--model", default=None, help="SB3 PPO zip (vecnormalize.pkl beside it)")
    ap.add_argument("--episodes", type=int_at_least(1), default=10)
    ap.add_argument("--json", default=None, help="write the results here")
    ap.add_argument("--backend", default=None, choices=["dem", "regression"])
    ap.add_argument("--env-kwargs", nargs="*", default=None)
    ap.add_argument("--seed", type=int_at_least(0), default=EVAL_SEED0)
    ap.add_argument("--sweep-csv", default=None)
    ap.add_argument("--plots", default=None, help="folder for the episode plot")
    ap.add_argument("--jobs", type=int_at_least(1), default=1,
                    help="worker processes for the episodes")
    ap.add_argument("--only", nargs="*", default=None,
                    help="keep the policies whose names contain one of these strings")
    ap.add_argument("--constant", nargs="+", type=finite_float, default=None,
                    metavar="V N", help="extra constant policies: pairs of forward speed "
                    "(m/s) and shaft speed (r/min), e.g. --constant 0.45 65 0.45 100")
    args = ap.parse_args(argv)
    constants: list[tuple[float, float]] = []
    if args.constant is not None:
        if len(args.constant) % 2:
            ap.error(f"--constant {args.constant}: give pairs of forward speed and shaft speed")
        constants = list(zip(args.constant[::2], args.constant[1::2], strict=True))
    kw = parse_env_kwargs(ap, args.env_kwargs)
    if args.backend:
        kw["backend"] = args.backend
    for flag, path in (("--model", args.model), ("--sweep-csv", args.sweep_csv)):
        if path is not None and not Path(path).is_file():
            ap.error(f"{flag} {path!r}: no such file")
    try:  # outputs and env arguments checked before any episode runs
        if args.json:
            check_output_path(args.json, "--json")
        if args.plots:
            check_output_path(args.plots, "--plots", is_dir=True)
        probe = gym.make("ShovelSoil-v0", **kw)
        for v, n in constants:
            probe.unwrapped.check_setpoints(v, n)
        probe.close()
    except (TypeError, ValueError) as exc:
        ap.error(str(exc))
    pols = default_policies(args.model, args.sweep_csv, constants)
    if args.only:
        pols = [p for p in pols if any(s in p.name for s in args.only)]
        if not pols:
            raise SystemExit(f"--only {args.only}: no policy name contains any of these")
    if args.jobs > 1:
        res = evaluate_parallel(args.model, args.sweep_csv, [p.name for p in pols], kw,
                                args.episodes, args.seed, args.jobs, constants)
    else:
        res = evaluate(pols, kw, args.episodes, args.seed)
    print(format_table(res))
    if args.json:
        write_json(args.json, {"env_kwargs": kw, "seed0": args.seed, "results": res})
    if args.plots:
        show = [p for p in pols if not isinstance(p, RandomPolicy)][:2]
        print(plot_episode(kw, show, args.seed, Path(args.plots) / "episode.png"))


if __name__ == "__main__":
    main()
