"""``swarmstage sim --video F.mp4``: the run seen from above, from its trace.

One video frame per control tick (10 fps: real time): the arena, every step's pattern outlines
in their colours (moved with the step's animation), the goals (small grey rings), the robots as
discs in their LED colour (the colour of the pattern their goal belongs to; grey without a goal)
with a heading tick and a short trail, static obstacles and intruders as dark shapes, and the
simulated time, step and animation time stamped.
Written with OpenCV's VideoWriter (``.mp4``: mp4v, ``.avi``: MJPG) or, for ``.gif``, OpenCV's
``imwriteanimation`` (OpenCV >= 4.11).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import shapely

from planner.animation import Animation
from planner.morph import FrameSequence
from planner.patterns import Pattern
from planner.show import Show, Step

TRAIL_TICKS = 15  # ticks of trail behind each robot (1.5 s at 10 Hz)
_GREY = (150, 150, 150)
_OBSTACLE_FILL = (70, 70, 70)  # BGR: static obstacles and intruders, dark but above the floor
_OBSTACLE_EDGE = (200, 200, 200)


def _draw_obstacles(img, canvas, trace: dict[str, np.ndarray], k: int) -> None:
    """The run's static obstacles (trace key ``obstacles``: filled polygons, walls as thick
    lines) and the intruders at tick k (trace key ``intruder`` (T, m, 3): x, y, radius, NaN
    while absent), as on the camera: dark shapes (docs/architecture.md section 13)."""
    import cv2

    for poly in trace.get("obstacles", ()):
        pts = canvas.px(np.asarray(poly, np.float64))
        if pts.shape[0] >= 3:
            cv2.fillPoly(img, [pts], _OBSTACLE_FILL, cv2.LINE_AA)
            cv2.polylines(img, [pts], True, _OBSTACLE_EDGE, 1, cv2.LINE_AA)
        elif pts.shape[0] == 2:
            cv2.line(img, tuple(pts[0]), tuple(pts[1]), _OBSTACLE_EDGE, 3, cv2.LINE_AA)
    intruder = trace.get("intruder")
    if intruder is None or np.ndim(intruder) != 3 or k >= len(intruder):
        return
    for x, y, r in np.asarray(intruder[k], np.float64):
        if np.isfinite(x) and np.isfinite(y) and np.isfinite(r) and r > 0:
            c = canvas.px([[x, y]])[0]
            rad = max(2, int(round(r * canvas.scale)))
            cv2.circle(img, tuple(c), rad, _OBSTACLE_FILL, -1, cv2.LINE_AA)
            cv2.circle(img, tuple(c), rad, _OBSTACLE_EDGE, 1, cv2.LINE_AA)


def _step_patterns(step: Step, a: float) -> list[Pattern]:
    """The step's patterns at animation time a s."""
    out = []
    for j, p in enumerate(step.patterns):
        m = step.motions[j] if j < len(step.motions) else None
        if isinstance(m, Animation):
            p = Pattern(p.kind, m.apply_geometry(p.geometry, a), p.color)
        elif isinstance(m, FrameSequence):
            p = m.patterns[min(int(math.floor(a * m.fps + 1e-9)), len(m) - 1)]
        out.append(p)
    return out


def motion_times(trace: dict[str, np.ndarray], show: Show) -> np.ndarray:
    """(T,) the animation time the goals show at each tick: ``anim`` while animating, 0
    before a dynamic step's animation, its duration after."""
    anim = np.asarray(trace.get("anim", np.full(len(trace["t"]), np.nan)), np.float64)
    steps = np.asarray(trace["step"])
    out = np.zeros(len(anim))
    for s in np.unique(steps):
        if not 0 <= s < len(show.steps) or not show.steps[s].dynamic:
            continue
        rows = np.flatnonzero(steps == s)
        live = rows[np.isfinite(anim[rows])]
        out[rows] = 0.0
        if live.size:
            out[live] = anim[live]
            out[rows[rows > live[-1]]] = show.steps[s].duration
    return out


class _Canvas:
    def __init__(self, half_extent: np.ndarray, size: int) -> None:
        hx, hy = (float(v) for v in half_extent)
        self.margin = 20
        self.scale = (size - 2 * self.margin) / (2 * max(hx, hy))
        self.hx, self.hy = hx, hy
        self.w = int(round(2 * hx * self.scale)) + 2 * self.margin
        self.h = int(round(2 * hy * self.scale)) + 2 * self.margin + 30  # text band below
        self.w += self.w % 2  # codecs want even sizes
        self.h += self.h % 2

    def px(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        x = self.margin + (xy[:, 0] + self.hx) * self.scale
        y = self.margin + (self.hy - xy[:, 1]) * self.scale
        return np.round(np.column_stack([x, y])).astype(np.int32)


def render_frames(
    trace: dict[str, np.ndarray],
    show: Show,
    half_extent: np.ndarray,
    *,
    size: int = 640,
    stride: int = 1,
):
    """Yield BGR uint8 frames (h, w, 3), one per ``stride`` ticks of the trace."""
    import cv2

    canvas = _Canvas(half_extent, size)
    t = np.asarray(trace["t"])
    pose = np.asarray(trace["pose"])
    goal = np.asarray(trace["goal"])
    steps = np.asarray(trace["step"])
    anim = np.asarray(trace.get("anim", np.full(len(t), np.nan)))
    radius = np.asarray(trace["radius"])
    when = motion_times(trace, show)
    n = pose.shape[1] if pose.ndim == 3 else 0
    rad_px = np.maximum(2, np.round(radius * canvas.scale)).astype(int)
    for k in range(0, len(t), stride):
        img = np.full((canvas.h, canvas.w, 3), 25, np.uint8)
        corners = canvas.px([[-canvas.hx, -canvas.hy], [canvas.hx, canvas.hy]])
        cv2.rectangle(img, tuple(corners[0]), tuple(corners[1]), (90, 90, 90), 1)
        _draw_obstacles(img, canvas, trace, k)
        s = int(steps[k])
        patterns: list[Pattern] = []
        if 0 <= s < len(show.steps):
            patterns = _step_patterns(show.steps[s], float(when[k]))
        for p in patterns:
            bgr = tuple(int(c) for c in p.color[::-1])
            for line in p.outline():
                pts = canvas.px(line)
                cv2.polylines(img, [pts], not p.is_line, bgr, 1, cv2.LINE_AA)
        g = goal[k]
        has = np.all(np.isfinite(g), axis=1)
        colors = np.tile(np.array(_GREY), (n, 1))
        if patterns and has.any():
            # each robot's LED colour: the pattern its goal belongs to (the nearest)
            pts = shapely.points(g[has])
            d = np.stack([shapely.distance(p.geometry, pts) for p in patterns])
            nearest = np.argmin(d, axis=0)
            colors[has] = np.array([patterns[j].color for j in nearest])
        for c in canvas.px(g[has]):
            cv2.circle(img, tuple(c), 3, (170, 170, 170), 1, cv2.LINE_AA)
        lo = max(0, k - TRAIL_TICKS)
        for i in range(n):
            p = pose[k, i]
            if not np.all(np.isfinite(p)):
                continue
            bgr = tuple(int(v) for v in colors[i][::-1])
            trail = pose[lo : k + 1, i, :2]
            trail = trail[np.all(np.isfinite(trail), axis=1)]
            if len(trail) > 1:
                dim = tuple(int(0.5 * v) for v in bgr)
                cv2.polylines(img, [canvas.px(trail)], False, dim, 1, cv2.LINE_AA)
            c = canvas.px(p[:2])[0]
            cv2.circle(img, tuple(c), int(rad_px[i]), bgr, -1, cv2.LINE_AA)
            tip = canvas.px(p[:2] + radius[i] * np.array([math.cos(p[2]), math.sin(p[2])]))[0]
            cv2.line(img, tuple(c), tuple(tip), (20, 20, 20), 1, cv2.LINE_AA)
        name = show.steps[s].name if 0 <= s < len(show.steps) else "-"
        text = f"t {t[k]:6.1f} s   step {s}: {name}"
        if math.isfinite(anim[k]):
            text += f"   a {anim[k]:5.1f} s"
        cv2.putText(
            img,
            text,
            (canvas.margin, canvas.h - 12),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (230, 230, 230),
            1,
            cv2.LINE_AA,
        )
        yield img


def write_video(
    path: str | Path,
    trace: dict[str, np.ndarray],
    show: Show,
    half_extent: np.ndarray,
    *,
    fps: float = 10.0,
    size: int = 640,
    stride: int = 1,
) -> int:
    """Write the trace as a video (module docstring); returns the number of frames written.
    ValueError naming the file when it cannot be written."""
    import cv2

    path = Path(path)
    suffix = path.suffix.lower()
    frames = render_frames(trace, show, half_extent, size=size, stride=stride)
    if suffix == ".gif":
        if not hasattr(cv2, "imwriteanimation"):
            raise ValueError(f"{path}: this OpenCV cannot write GIF; use .mp4")
        images = list(frames)
        anim = cv2.Animation()
        anim.frames = images
        anim.durations = [int(round(1000 / fps))] * len(images)
        if not cv2.imwriteanimation(str(path), anim):
            raise ValueError(f"{path}: OpenCV could not write the GIF")
        return len(images)
    fourcc = {".mp4": "mp4v", ".avi": "MJPG"}.get(suffix)
    if fourcc is None:
        raise ValueError(f"{path}: the video must be .mp4, .avi or .gif")
    count = 0
    writer = None
    try:
        for img in frames:
            if writer is None:
                h, w = img.shape[:2]
                writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (w, h))
                if not writer.isOpened():
                    raise ValueError(f"{path}: OpenCV could not open a {fourcc} video writer")
            writer.write(img)
            count += 1
    finally:
        if writer is not None:
            writer.release()
    return count
