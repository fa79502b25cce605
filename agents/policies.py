"""Policies that drive ShovelSoil-v0: the baselines and a wrapper for trained SB3 models.

Every policy is a callable ``policy(obs, env) -> action`` (``env`` is the Gymnasium env
the observation came from; baselines use it to turn speeds into actions) with a
``reset(seed)`` method called at the start of each episode and a ``name``.

Baselines (issue 6):

* :class:`ConstantPolicy`: fixed set-points, e.g. the paper's regression optimum
  (0.45 m/s, 140 r/min) or its two field operating points (0.2 m/s with 90 r/min,
  0.3 m/s with 140 r/min), or the best constant found by ``python -m agents.sweep``.
* :class:`LoadFeedbackPolicy`: a proportional controller that slows the machine when the
  last step's peak shaft torque rises above a reference.
* :class:`RandomPolicy`: uniform random actions (seeded).
* :class:`SB3Policy`: a trained Stable-Baselines3 model with its VecNormalize statistics.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

#: Observation index of the last step's peak shaft torque / 100 N m (see the env docs).
OBS_TORQUE_PEAK = 7


class ConstantPolicy:
    """Constant forward speed (m/s) and shaft speed (r/min), clipped to the env's ranges."""

    def __init__(self, forward_mps: float, shaft_rpm: float, name: str | None = None) -> None:
        self.forward_mps = float(forward_mps)
        self.shaft_rpm = float(shaft_rpm)
        self.name = name or f"constant {self.forward_mps:.2f} m/s {self.shaft_rpm:.0f} r/min"

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset."""

    def __call__(self, obs: np.ndarray, env: Any) -> np.ndarray:
        a = env.unwrapped.setpoints_to_action(self.forward_mps, self.shaft_rpm)
        return np.clip(a, -1.0, 1.0).astype(np.float32)


class LoadFeedbackPolicy:
    """Slow down when the torque rises: forward speed falls linearly with the peak torque.

    ``v = v_max - gain * max(0, T_peak - T_ref)`` (clipped to the range), shaft speed held
    at ``shaft_rpm``. Defaults: T_ref 150 N m, 0.002 m/s per N m (so 100 N m above the
    reference takes 0.2 m/s off), shaft at the range's maximum.
    """

    def __init__(
        self,
        torque_ref_Nm: float = 150.0,
        gain_mps_per_Nm: float = 0.002,
        shaft_rpm: float | None = None,
        name: str = "load feedback",
    ) -> None:
        self.torque_ref_Nm = float(torque_ref_Nm)
        self.gain = float(gain_mps_per_Nm)
        self.shaft_rpm = shaft_rpm
        self.name = name

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset."""

    def __call__(self, obs: np.ndarray, env: Any) -> np.ndarray:
        u = env.unwrapped
        lo, hi = u.forward_range
        t_peak = float(obs[OBS_TORQUE_PEAK]) * 100.0
        v = float(np.clip(hi - self.gain * max(0.0, t_peak - self.torque_ref_Nm), lo, hi))
        n = u.shaft_range[1] if self.shaft_rpm is None else self.shaft_rpm
        return np.clip(u.setpoints_to_action(v, n), -1.0, 1.0).astype(np.float32)


class RandomPolicy:
    """Uniform random actions in [-1, 1]^2 from a seeded generator."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Reseed for the episode (so every evaluation is reproducible)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def __call__(self, obs: np.ndarray, env: Any) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, size=2).astype(np.float32)


class SB3Policy:
    """A trained SB3 model (deterministic actions) with its saved VecNormalize statistics."""

    def __init__(
        self, model_path: str | Path, vecnormalize_path: str | Path | None = None, name: str = "PPO"
    ) -> None:
        import pickle

        from stable_baselines3 import PPO

        self.model = PPO.load(str(model_path), device="cpu")
        self.obs_rms = None
        self.clip_obs = 10.0
        self.epsilon = 1e-8
        if vecnormalize_path is not None and Path(vecnormalize_path).exists():
            with open(vecnormalize_path, "rb") as fh:
                vn = pickle.load(fh)
            if getattr(vn, "norm_obs", False):
                self.obs_rms = vn.obs_rms
                self.clip_obs = vn.clip_obs
                self.epsilon = vn.epsilon
        self.name = name

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset (the policy is feed-forward)."""

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Apply the training run's observation normalisation."""
        if self.obs_rms is None:
            return obs
        z = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def __call__(self, obs: np.ndarray, env: Any) -> np.ndarray:
        action, _ = self.model.predict(self.normalize(obs), deterministic=True)
        return np.asarray(action, dtype=np.float32)


def paper_baselines(shaft_range_rpm: tuple[float, float] | None = None) -> list:
    """The constant policies of the paper: its regression optimum and its two field points."""
    return [
        ConstantPolicy(0.45, 140.0, name="regression optimum 0.45 m/s 140 r/min"),
        ConstantPolicy(0.2, 90.0, name="field point 0.2 m/s 90 r/min"),
        ConstantPolicy(0.3, 140.0, name="field point 0.3 m/s 140 r/min"),
    ]
