"""An independent, slow reference for the shovel mechanism (tests only).

Positions come from Newton's method on the paper's closed-vector equation (Eq. 8),
    l1 e^{i th1} + l2 e^{i th2} = l3 e^{i th3} + l4 e^{i th4},
continued from one crank angle to the next, not from the circle-intersection formula
that ``shovel_env.geometry`` uses. Loads come from Lagrange's equation of the 1-DOF
mechanism at constant crank speed:
    tau = 1/2 J'(th1) w^2 + dV/dth1 - Q(th1),
J the generalised inertia sum(m |d r_cg/d th1|^2 + I (d phi/d th1)^2), V the potential
energy, Q the generalised force of external loads.
"""

from __future__ import annotations

import numpy as np


def loop_closure(
    l1: float, l2: float, l3: float, l4: float, th4: float, th1: float, guess: tuple[float, float]
) -> tuple[float, float]:
    """Solve Eq. 8 for (th2, th3) by Newton's method from ``guess``."""
    th2, th3 = guess
    for _ in range(50):
        f = (
            l1 * np.exp(1j * th1)
            + l2 * np.exp(1j * th2)
            - l3 * np.exp(1j * th3)
            - l4 * np.exp(1j * th4)
        )
        # Jacobian of (Re f, Im f) with respect to (th2, th3).
        d2 = 1j * l2 * np.exp(1j * th2)
        d3 = -1j * l3 * np.exp(1j * th3)
        jac = np.array([[d2.real, d3.real], [d2.imag, d3.imag]])
        step = np.linalg.solve(jac, -np.array([f.real, f.imag]))
        th2 += step[0]
        th3 += step[1]
        if np.abs(step).max() < 1e-14:
            break
    return float(th2), float(th3)


class ReferenceMechanism:
    """Reference kinematics and inverse dynamics for a ``Linkage``'s geometry and masses."""

    def __init__(self, link) -> None:
        fb = link.fourbar
        self.l1, self.l2, self.l3, self.l4, self.l5 = fb.l1, fb.l2, fb.l3, fb.l4, fb.l5
        self.th4 = fb.frame_angle_rad
        self.link = link
        # Start the continuation from the linkage's own initial pose (branch choice).
        pos = link.positions()
        b = np.subtract(pos["B"], pos["A"])
        c = np.subtract(pos["C"], pos["A"])
        d = np.subtract(pos["D"], pos["A"])
        self._last = (
            float(np.arctan2(*(c - b)[::-1])),
            float(np.arctan2(*(c - d)[::-1])),
        )
        self._last_th1 = float(np.arctan2(b[1], b[0]))

    def angles(self, th1: float) -> tuple[float, float]:
        """(th2, th3) at crank angle th1, continued from the last call in small steps."""
        n = max(1, int(np.ceil(abs(th1 - self._last_th1) / 0.05)))
        guess = self._last
        for t in np.linspace(self._last_th1, th1, n + 1)[1:]:
            guess = loop_closure(self.l1, self.l2, self.l3, self.l4, self.th4, t, guess)
        self._last, self._last_th1 = guess, th1
        return guess

    def points(self, th1: float, knife_uv: np.ndarray) -> dict[str, np.ndarray]:
        """Positions relative to A of B, C, D, E and a knife point (u, v), metres."""
        th2, th3 = self.angles(th1)
        b = self.l1 * np.array([np.cos(th1), np.sin(th1)])
        e2 = np.array([np.cos(th2), np.sin(th2)])
        c = b + self.l2 * e2
        d = self.l4 * np.array([np.cos(self.th4), np.sin(self.th4)])
        e = c + self.l5 * e2
        n_cut = np.array([e2[1], -e2[0]])
        return {"B": b, "C": c, "D": d, "E": e, "knife": e + knife_uv[0] * e2 + knife_uv[1] * n_cut}

    def _cogs(self, th1: float) -> list[tuple[float, float, np.ndarray, float]]:
        """(mass, inertia, centre of gravity rel. A, body angle) of crank, rod, rocker."""
        th2, th3 = self.angles(th1)
        p = self.points(th1, np.zeros(2))
        out = []
        for body, origin, ang in (
            (self.link.crank, np.zeros(2), th1),
            (self.link.rod, p["B"], th2),
            (self.link.rocker, p["D"], th3),
        ):
            c, s = np.cos(ang), np.sin(ang)
            gx, gy = body.center_of_gravity
            out.append(
                (body.mass, body.moment, origin + np.array([c * gx - s * gy, s * gx + c * gy]), ang)
            )
        return out

    def torque(
        self,
        th1: float,
        omega: float,
        tip_force: np.ndarray | None = None,
        knife_uv: np.ndarray | None = None,
        g: float = 9.81,
        h: float = 1e-5,
    ) -> float:
        """Motor torque, N m, at constant crank speed ``omega`` (rad/s) with an optional
        force on a knife point."""

        def inertia(t: float) -> float:
            a, b = self._cogs(t + h), self._cogs(t - h)
            return sum(
                pa[0] * np.sum(((pa[2] - pb[2]) / (2 * h)) ** 2)
                + pa[1] * ((pa[3] - pb[3]) / (2 * h)) ** 2
                for pa, pb in zip(a, b, strict=True)
            )

        def potential(t: float) -> float:
            return sum(m * g * cog[1] for m, _, cog, _ in self._cogs(t))

        tau = 0.5 * (inertia(th1 + h) - inertia(th1 - h)) / (2 * h) * omega**2
        tau += (potential(th1 + h) - potential(th1 - h)) / (2 * h)
        if tip_force is not None:
            jac = (
                self.points(th1 + h, knife_uv)["knife"] - self.points(th1 - h, knife_uv)["knife"]
            ) / (2 * h)
            tau -= float(np.dot(jac, tip_force))
        self.angles(th1)
        return float(tau)
