"""Whole-or-nothing file output (every file is written to a temporary name beside its
target and renamed into place, so an interrupted run never leaves a half-written file),
and the small command-line helpers the commands share."""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any


def atomic_write(path: str | os.PathLike, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)`` and rename the result to ``path``; returns ``path``."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=target.suffix)
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write a text file whole or not at all."""

    def _w(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    return atomic_write(path, _w)


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    """Write a JSON file (indented, sorted keys) whole or not at all."""
    return write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def save_figure(fig: Any, path: str | os.PathLike, **kwargs: Any) -> Path:
    """Save a matplotlib figure whole or not at all (format from the suffix)."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format=fmt, **kwargs))


def print_results(res: dict[str, Any], as_json: bool, width: int = 24) -> None:
    """Print a benchmark's figures: one JSON object, or aligned ``name value`` lines."""
    if as_json:
        print(json.dumps(res))
        return
    for key, val in res.items():
        print(f"{key:{width}s} {val:.4g}" if isinstance(val, float) else f"{key:{width}s} {val}")


def parse_kv(items: list[str] | None) -> dict[str, Any]:
    """``key=value`` strings to a dict; values parsed as JSON where possible."""
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"item {item!r} must look like key=value")
        k, v = item.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
        if isinstance(out[k], list):
            out[k] = tuple(out[k])
    return out


def constant_episode_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """Command-line parser of the commands that run one constant-speed episode: --forward
    (m/s), --shaft (r/min), --seed, --env-kwargs key=value ..., --json."""
    ap = argparse.ArgumentParser(prog=prog, description=description)
    ap.add_argument("--forward", type=float, default=0.45, help="forward speed, m/s")
    ap.add_argument("--shaft", type=float, default=140.0, help="shaft speed, r/min")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--env-kwargs", nargs="*", default=None)
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    return ap


def constant_episode_kwargs(env_kwargs: dict[str, Any] | None) -> dict[str, Any]:
    """The env arguments of the constant-speed diagnostics: uniform soil unless
    ``env_kwargs`` says otherwise, always the DEM backend."""
    return {"soil_variation": 0.0, **(env_kwargs or {}), "backend": "dem"}


def parse_env_kwargs(ap: argparse.ArgumentParser, items: list[str] | None) -> dict[str, Any]:
    """:func:`parse_kv`, a malformed item reported as the parser's usage error."""
    try:
        return parse_kv(items)
    except ValueError as exc:
        ap.error(str(exc))
