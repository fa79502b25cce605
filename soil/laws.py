"""Contact and bond laws as small njit functions (SI units throughout).

Sign conventions (plane, z out of the page)
-------------------------------------------
For a pair (i, j): ``n`` is the unit vector from i to j, ``t = (-n_y, n_x)``. The contact
point lies at ``a_i = d r_i / (r_i + r_j)`` from i and ``a_j = d - a_i`` from j, so that a
rigid rotation of the pair gives no tangential motion and tangential couples conserve
angular momentum exactly. The relative velocity of j with respect to i at the contact is

    v_n = (v_j - v_i) . n,        v_t = (v_j - v_i) . t - omega_i a_i - omega_j a_j.

The force on i is ``-F_n n + F_t t`` (on j the opposite), the torques are
``a_i F_t + M_r`` on i and ``a_j F_t - M_r`` on j. For a wall or a tool, j is the wall,
``a_i`` is the distance from the particle centre to the wall surface, ``R* = r_i`` and
``m* = m_i``.

Hertz-Mindlin (no slip), as in EDEM's "Hertz-Mindlin (no slip)" (DEM Solutions, EDEM
2020 theory reference; Mindlin 1949; Tsuji, Tanaka and Ishida 1992)
---------------------------------------------------------------------------------------
    E*: 1/E* = (1 - nu_1^2)/E_1 + (1 - nu_2^2)/E_2,   G*: 1/G* = (2 - nu_1)/G_1 + (2 - nu_2)/G_2
    R* = R_1 R_2/(R_1 + R_2),  m* = m_1 m_2/(m_1 + m_2)
    F_n = 4/3 E* sqrt(R*) delta^(3/2) - c_n v_n,   S_n = 2 E* sqrt(R* delta),
    c_n = alpha sqrt(S_n m*),  F_n clamped at >= 0 (damping never pulls)
    delta_t += v_t dt,  S_t = 8 G* sqrt(R* delta),  F_t = S_t delta_t + c_t v_t,
    c_t = alpha sqrt(S_t m*),  |F_t| <= mu F_n (Coulomb; when sliding, F_t = +-mu F_n and
    the spring is reset to delta_t = F_t / S_t).

EDEM writes ``alpha = 2 sqrt(5/6) |beta|`` with ``beta = ln e / sqrt(ln^2 e + pi^2)``.
That relation is exact for a linear spring-dashpot only; for the Hertz spring it gives a
restitution that differs from ``e`` (0.550 for e = 0.5, 0.397 for e = 0.3). Here ``alpha``
is instead found by solving the dimensionless damped-Hertz collision (see
:func:`restitution_of_alpha`, velocity- and size-independent), so that a head-on collision
returns exactly the set coefficient of restitution; ``beta`` is kept as the starting guess.
The same ``alpha`` sets the tangential dashpot, which is therefore 1.18 times EDEM's for
e = 0.5 (soil-soil) and 1.39 times for e = 0.3 (soil-steel).

Rolling resistance: elastic-plastic spring-dashpot (EPSD, model C of Ai, Chen, Rotter and
Ooi 2011, Powder Technology 206, 269-282)
---------------------------------------------------------------------------------------
    k_r = 2.25 S_n mu_r^2 R*^2,   M_r^k += -k_r (omega_i - omega_j) dt,
    |M_r^k| <= mu_r R* F_n,        M_r = M_r^k - c_r (omega_i - omega_j),
    c_r = 2 eta_r sqrt(I_r k_r) while the spring is below the limit (0 at the limit),
    1/I_r = 1/(I_i + m_i r_i^2) + 1/(I_j + m_j r_j^2)   (I_r = I_i + m_i r_i^2 for walls).

The torque limit's lever is R*, as in Ai et al.'s model C: for two particles of radius r
it is r/2, half the lever of EDEM's standard rolling friction (a constant torque
mu_r R_i F_n, R_i the distance from the particle's centre to the contact point, about r).
So a mu_r taken from an EDEM set (Table 3's 0.15 soil-soil) limits particle-particle
rolling at half EDEM's torque; against walls and tools R* = r_i and the limits agree.

Parallel bond (Potyondy and Cundall 2004, Int. J. Rock Mech. Min. Sci. 41, 1329; EDEM
"Hertz-Mindlin with bonding")
---------------------------------------------------------------------------------------
A bond is a cylinder of radius ``R_B`` (cross-section ``A = pi R_B^2``, second moment
``I = pi R_B^4/4``) with stiffness per area ``k_n``, ``k_s`` (Pa/m), formed stress-free:

    F_n^b = k_n A (d - d_0)            (positive in tension, exact from the distance)
    F_s^b += k_s A v_t dt              (incremental, along t)
    M^b  = k_n I ((theta_j - theta_i) - (theta_j - theta_i)_0)   (bending, exact)
    sigma = F_n^b/A + |M^b| R_B / I,   tau = |F_s^b| / A
    breaks for good in tension when sigma >= sigma_c, otherwise in shear when tau >= tau_c.

Compression cannot break a bond: ``F_n^b < 0`` lowers ``sigma``. Bonded particles that
overlap also carry their Hertz contact, which takes the compression, and a soil fails in
compression only through the tensile and shear micro-cracks that the compression drives
(Potyondy and Cundall 2004 check the tensile strength only on the tension side). A
viscous bond dashpot ``c = 2 zeta sqrt(K m*)`` (``zeta`` the bond damping ratio, 0 in
EDEM) acts on v_n, v_t and the relative spin; it is excluded from the break stresses.
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import njit_inline, njit_serial


@njit_inline
def hertz_mindlin(
    delta: float,
    v_n: float,
    v_t: float,
    w_rel: float,
    vd_n: float,
    vd_t: float,
    wd_rel: float,
    dt: float,
    hist_t: float,
    hist_r: float,
    e_star: float,
    g_star: float,
    r_star: float,
    m_star: float,
    i_roll: float,
    mu: float,
    mu_r: float,
    alpha: float,
    eta_r: float,
):
    """One Hertz-Mindlin contact with EPSD rolling resistance (equations in the module doc).

    Args: overlap ``delta`` (m, > 0); relative normal and tangential velocity of the
    second body at the contact ``v_n``, ``v_t`` (m/s) and relative spin
    ``w_rel = omega_i - omega_j`` (rad/s) over the step (they drive the springs); the same
    three for the dashpots (the kernels pass the same half-step values); time step (s);
    tangential spring displacement (m) and rolling spring moment (N m) from the previous
    step; E* (Pa), G* (Pa), R* (m), m* (kg), I_r (kg m^2); friction; rolling friction;
    damping coefficient ``alpha`` (-); rolling damping ratio (-).

    Returns ``(F_n, F_t, M_r, hist_t, hist_r)``: repulsive normal force (N, >= 0),
    tangential force on the first body along t (N), rolling moment on the first body
    (N m), and the updated histories.
    """
    sq = math.sqrt(r_star * delta)
    s_n = 2.0 * e_star * sq
    f_n = (4.0 / 3.0) * e_star * sq * delta - alpha * math.sqrt(s_n * m_star) * vd_n
    if f_n < 0.0:
        f_n = 0.0
    s_t = 8.0 * g_star * sq
    hist_t += v_t * dt
    f_t = s_t * hist_t + alpha * math.sqrt(s_t * m_star) * vd_t
    f_lim = mu * f_n
    if abs(f_t) > f_lim:
        f_t = f_lim if f_t > 0.0 else -f_lim
        hist_t = f_t / s_t if s_t > 0.0 else 0.0
    m_r = 0.0
    if mu_r > 0.0:
        k_r = 2.25 * s_n * mu_r * mu_r * r_star * r_star
        hist_r -= k_r * w_rel * dt
        m_lim = mu_r * r_star * f_n
        if abs(hist_r) >= m_lim:
            hist_r = m_lim if hist_r > 0.0 else -m_lim
            m_r = hist_r
        else:
            m_r = hist_r - 2.0 * eta_r * math.sqrt(i_roll * k_r) * wd_rel
    else:
        hist_r = 0.0
    return f_n, f_t, m_r, hist_t, hist_r


@njit_serial
def restitution_of_alpha(alpha: float) -> float:
    """Coefficient of restitution of a head-on damped Hertz collision (dimensionless).

    Integrates ``x'' = -(x^1.5 + alpha sqrt(1.5) x^0.25 x')`` clamped at zero force, with
    ``x(0) = 0, x'(0) = 1`` (units where m* = 4/3 E* sqrt(R*) = v_0 = 1; the result is the
    same for every mass, stiffness and speed), by RK4 until the overlap returns to zero, and
    returns the rebound speed. ``alpha`` is the damping coefficient of
    :func:`hertz_mindlin` (``c_n = alpha sqrt(S_n m*)``).
    """
    c = alpha * math.sqrt(1.5)
    h = 2.0e-4  # the undamped contact lasts about 3.2 time units
    x = 0.0
    v = 1.0
    for _ in range(400000):
        k1x = v
        xs = max(x, 0.0)
        k1v = -max(xs**1.5 + c * xs**0.25 * v, 0.0)
        x2 = x + 0.5 * h * k1x
        v2 = v + 0.5 * h * k1v
        xs = max(x2, 0.0)
        k2v = -max(xs**1.5 + c * xs**0.25 * v2, 0.0)
        x3 = x + 0.5 * h * v2
        v3 = v + 0.5 * h * k2v
        xs = max(x3, 0.0)
        k3v = -max(xs**1.5 + c * xs**0.25 * v3, 0.0)
        x4 = x + h * v3
        v4 = v + h * k3v
        xs = max(x4, 0.0)
        k4v = -max(xs**1.5 + c * xs**0.25 * v4, 0.0)
        xn = x + h / 6.0 * (k1x + 2.0 * v2 + 2.0 * v3 + v4)
        vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        if xn <= 0.0 and vn < 0.0:
            # linear interpolation of the exit speed to the zero crossing
            return -(v + (vn - v) * x / (x - xn))
        if vn >= 0.0 and xn > 0.0 and x > 0.0 and v < 0.0:
            return 0.0  # the damping stopped it inside the contact
        x = xn
        v = vn
    return 0.0


def edem_beta(e: float) -> float:
    """EDEM's damping ratio ``beta = ln e / sqrt(ln^2 e + pi^2)`` (negative, e in (0, 1])."""
    if e >= 1.0:
        return 0.0
    le = math.log(e)
    return le / math.sqrt(le * le + math.pi * math.pi)


def alpha_for_restitution(e: float) -> float:
    """Damping coefficient ``alpha`` of :func:`hertz_mindlin` that gives restitution ``e``.

    Bisection on :func:`restitution_of_alpha` (monotone decreasing), to 1e-10 in alpha.
    ``e = 1`` gives 0 (no damping).
    """
    if not 0.0 < e <= 1.0:
        raise ValueError(f"restitution={e} must be in (0, 1]")
    if e == 1.0:
        return 0.0
    lo, hi = 0.0, 2.0 * math.sqrt(5.0 / 6.0) * abs(edem_beta(e))
    while restitution_of_alpha(hi) > e:
        hi *= 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if restitution_of_alpha(mid) > e:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-10:
            break
    return 0.5 * (lo + hi)


def effective_moduli(
    e1: float, nu1: float, e2: float, nu2: float
) -> tuple[float, float]:
    """Hertz-Mindlin E* and G* (Pa) of two materials given Young's moduli and Poisson ratios."""
    g1 = e1 / (2.0 * (1.0 + nu1))
    g2 = e2 / (2.0 * (1.0 + nu2))
    e_star = 1.0 / ((1.0 - nu1 * nu1) / e1 + (1.0 - nu2 * nu2) / e2)
    g_star = 1.0 / ((2.0 - nu1) / g1 + (2.0 - nu2) / g2)
    return e_star, g_star


def hertz_energy(delta: np.ndarray, e_star: float, r_star: np.ndarray) -> np.ndarray:
    """Elastic energy (J) stored in Hertz contacts: 8/15 E* sqrt(R*) delta^(5/2)."""
    d = np.maximum(delta, 0.0)
    return (8.0 / 15.0) * e_star * np.sqrt(r_star) * d**2.5
