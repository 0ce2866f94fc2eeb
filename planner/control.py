"""Preferred velocity towards the assigned goal (seed paper eq. 5)."""

from __future__ import annotations

import numpy as np


def check_gain(vp: float, ka: float, dt: float) -> None:
    """Raise ValueError unless Ka >= Vp * dt (else the P-controller overshoots and oscillates).

    vp: preferred speed Vp, m/s. ka: slowdown distance Ka, m. dt: control period, s.
    """
    if not (vp > 0 and ka > 0 and dt > 0):
        raise ValueError(f"need Vp > 0, Ka > 0, dt > 0 (got Vp={vp}, Ka={ka}, dt={dt})")
    if ka < vp * dt:
        raise ValueError(
            f"slowdown distance Ka={ka} m must be >= Vp*dt = {vp * dt} m "
            f"(Vp={vp} m/s, dt={dt} s) or the robots oscillate around their goals"
        )


def preferred_velocity(
    positions: np.ndarray, targets: np.ndarray, *, vp: float, ka: float
) -> np.ndarray:
    """v_pref = Vp * min(1, d / Ka) * (g - p) / d, d = ||g - p||  (eq. 5).

    positions, targets: (n, 2), m. vp: m/s. ka: m. Returns (n, 2) m/s; exactly zero where a
    robot sits on its target (no division by zero, no NaN). Written as
    (g - p) * min(Vp / d, Vp / Ka) so d = 0 needs no special case beyond the division guard.
    """
    p = np.asarray(positions, dtype=np.float64)
    g = np.asarray(targets, dtype=np.float64)
    if p.shape != g.shape or p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"positions and targets must both be (n, 2), got {p.shape}, {g.shape}")
    if not (vp > 0 and ka > 0):
        raise ValueError(f"need Vp > 0 and Ka > 0 (got Vp={vp}, Ka={ka})")
    delta = g - p
    d = np.hypot(delta[:, 0], delta[:, 1])
    # Vp/d for d >= Ka, Vp/Ka inside the slowdown disc (covers d == 0 without dividing).
    gain = np.where(d > ka, vp / np.where(d > ka, d, 1.0), vp / ka)
    return delta * gain[:, None]


V_PREF_PERTURBATION = 0.01  # m/s, the largest symmetry-breaking perturbation (mean 5 mm/s)


def perturb_preferred(
    preferred: np.ndarray,
    rng: np.random.Generator,
    *,
    vp: float,
    magnitude: float = V_PREF_PERTURBATION,
) -> np.ndarray:
    """v_pref plus a small random vector, as RVO2's examples do to break the livelock of exactly
    symmetric situations (two robots head-on, a swap across a ring): per robot a uniform angle
    and a magnitude uniform in [0, magnitude] m/s, scaled by min(1, |v_pref| / vp) so that it
    fades out as a robot reaches its goal (no jitter at rest).

    preferred (n, 2) m/s; rng: a seeded Generator (2 n draws per call, whatever the values,
    so a run is deterministic for a seed); vp: the preferred speed Vp, m/s. Returns (n, 2).
    """
    pref = np.asarray(preferred, dtype=np.float64)
    if pref.ndim != 2 or pref.shape[1] != 2:
        raise ValueError(f"preferred must be (n, 2), got {pref.shape}")
    if not (vp > 0 and magnitude >= 0):
        raise ValueError(f"need vp > 0 and magnitude >= 0 (got vp={vp}, magnitude={magnitude})")
    draws = rng.random((pref.shape[0], 2))
    angle = 2.0 * np.pi * draws[:, 0]
    speed = np.hypot(pref[:, 0], pref[:, 1])
    size = magnitude * draws[:, 1] * np.minimum(1.0, speed / vp)
    return pref + size[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])


def feed_forward(preferred: np.ndarray, goal_velocity: np.ndarray, *, vmax: float) -> np.ndarray:
    """v_pref = v_goal + eq. 5, clipped to vmax: a moving goal's velocity fed forward
    (docs/architecture.md section 12; eq. 5 alone lags a goal moving at v by |v| Ka / Vp).

    preferred (n, 2) m/s (eq. 5), goal_velocity (n, 2) m/s, vmax m/s. Returns (n, 2) m/s.
    """
    out = np.asarray(preferred, dtype=np.float64) + np.asarray(goal_velocity, dtype=np.float64)
    speed = np.hypot(out[:, 0], out[:, 1])
    over = speed > vmax
    out[over] *= (vmax / speed[over])[:, None]
    return out
