"""Unicycle (v, w) <-> differential-drive wheel speeds in motor steps/s
(docs/architecture.md section 3.5).

    v_left  = v - w * lw / 2          v_right = v + w * lw / 2            (m/s)
    steps/s = v_wheel / (pi * dw) * steps_per_revolution, rounded, clamped to +-max_wheel_steps

The clamp is applied whatever the caller asked: nothing above the motor limit ever reaches a
robot. Non-finite inputs (NaN, inf) become 0 steps/s, i.e. that robot stops.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

INT16_MAX = 32767


class WheelGeometry(Protocol):
    """The RobotType attributes the radio needs (radio does not import planner)."""

    @property
    def wheel_base(self) -> float: ...  # lw, m

    @property
    def wheel_diameter(self) -> float: ...  # dw, m

    @property
    def steps_per_revolution(self) -> int: ...

    @property
    def max_wheel_steps(self) -> int: ...  # steps/s


def clamp_steps(steps: np.ndarray, max_wheel_steps: int | None) -> np.ndarray:
    """Round float or int steps/s to int16, clamped to +-max_wheel_steps (None: the int16 range).

    Non-finite values become 0. Returns a new (n,) int16 array.
    """
    if max_wheel_steps is None:
        lo, hi = -INT16_MAX - 1, INT16_MAX
    else:
        hi = int(min(max_wheel_steps, INT16_MAX))
        if hi < 0:
            raise ValueError(f"max_wheel_steps must be >= 0, got {max_wheel_steps}")
        lo = -hi
    arr = np.asarray(steps)
    if arr.dtype.kind == "f":
        arr = np.where(np.isfinite(arr), np.rint(arr), 0.0)
    elif arr.dtype.kind not in "iub":
        raise ValueError(f"wheel steps must be numeric, got dtype {arr.dtype}")
    return np.clip(arr, lo, hi).astype(np.int16)


def to_wheel_steps(
    v: np.ndarray, w: np.ndarray, robot: WheelGeometry
) -> tuple[np.ndarray, np.ndarray]:
    """(n,) forward speeds v (m/s) and turn rates w (rad/s, CCW positive) -> (left, right) wheel
    speeds, each (n,) int16 steps/s, rounded to nearest and clamped to +-robot.max_wheel_steps."""
    v = np.atleast_1d(np.asarray(v, dtype=np.float64))
    w = np.atleast_1d(np.asarray(w, dtype=np.float64))
    half = 0.5 * robot.wheel_base * w
    per_metre = robot.steps_per_revolution / (np.pi * robot.wheel_diameter)  # steps per m of rim
    with np.errstate(invalid="ignore", over="ignore"):
        left = (v - half) * per_metre
        right = (v + half) * per_metre
    return clamp_steps(left, robot.max_wheel_steps), clamp_steps(right, robot.max_wheel_steps)


def from_wheel_steps(
    left: np.ndarray, right: np.ndarray, robot: WheelGeometry
) -> tuple[np.ndarray, np.ndarray]:
    """(n,) left/right wheel speeds in steps/s -> (v (m/s), w (rad/s)), each (n,) float64."""
    metres_per_step = np.pi * robot.wheel_diameter / robot.steps_per_revolution
    vl = np.atleast_1d(np.asarray(left, dtype=np.float64)) * metres_per_step
    vr = np.atleast_1d(np.asarray(right, dtype=np.float64)) * metres_per_step
    return 0.5 * (vl + vr), (vr - vl) / robot.wheel_base
