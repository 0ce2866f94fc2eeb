"""A robot standing still is never invisible (issue 17), on the simulated camera's realistic
frames (simrobots.camera_effects.realistic: bloom, glare, hot spots, MJPEG, dropped bursts,
a calibration 1 px off).

Robots put down still at t = 0 and mid-run: one in the open, one with its F LED merged into a
glare patch (no R/F pair ever: seen by R and C alone), one with its R LED 10 mm from an LED-like
reflection (inside the reflection's hot zone, a blob of its own), one beside a streak, one at
the arena's corner, one whose C LED is always covered (its ID cannot be read), one that drives
up to a reflection and stops with its F LED merged into it (the full loop's case, seed 1207),
one picked up and put down elsewhere. After a short warm-up every robot must be, in every
frame, identified (its locked row, detected in the last 0.15 s, within 2 cm) or anonymous
(within 2 cm); none is ever reported with a wrong ID; every robot whose C can be seen is
identified within 4 s of being put down; no hot spot is learned on a robot's LED.
"""

from __future__ import annotations

import numpy as np
import pytest

from simrobots.camera import Occlusion, SimCamera, led_positions
from simrobots.camera_effects import realistic
from swarmstage.config import load_arena
from tracker.camera_model import CameraModel
from tracker.hotspots import HotSpots
from tracker.ledcode import codes_as_arrays, generate_codebook
from tracker.tracker import Tracker

FPS = 30.0
BIT = 1.0 / 15.0
WARM = 1.5  # s after a robot is put down: its C has blinked (a code cycle is 0.73 s)
TOL = 0.02  # m


def _pose_with_led_at(led: int, at: np.ndarray, theta: float) -> np.ndarray:
    """The pose [x, y, theta] whose LED ``led`` (0 R, 1 F, 2 C) lies at ``at`` (2,) m."""
    body = led_positions(np.array([[0.0, 0.0, theta]]))[0, led]
    return np.array([at[0] - body[0], at[1] - body[1], theta])


def _beside(spot: np.ndarray, led: int, gap: float, away: float) -> np.ndarray:
    """A pose with LED ``led`` ``gap`` m from ``spot`` on the side at angle ``away`` (rad), the
    robot's body further out on that side (its LED points at the spot)."""
    u = np.array([np.cos(away), np.sin(away)])
    at = spot + gap * u
    # heading: F towards the spot for F, away from it for R (the body always outside)
    theta = away + np.pi if led == 1 else away
    return _pose_with_led_at(led, at, theta)


def scenario(seed: int = 11):
    """(camera, tracker, poses (T, n, 3), times (T,), put_down (n,) s, readable (n,) bool)."""
    model = CameraModel(load_arena().camera)
    n = 9
    codes = generate_codebook(n)
    occl = [Occlusion(5, 0.0, 1e9, leds="C")]  # robot 5: its ID cannot be read
    cam = SimCamera(
        model, codes_as_arrays(codes), BIT, seed=seed, profile=realistic(), occlusions=occl
    )
    spots = cam.render_model.pixels_to_arena(cam._realistic.hot_spot_centres)  # true places
    # kinds, cycling: LED-like dot, glare patch, dot, streak, faint
    dot, glare, dot2, streak = spots[0], spots[1], spots[2], spots[3]
    t = np.arange(int(9.0 * FPS)) / FPS
    T = t.size
    poses = np.full((T, n, 3), np.nan)
    put = np.zeros(n)
    # 0: in the open, from t = 0 (placed below, away from every reflection)
    # 1: F LED 6 mm from the glare patch's centre, from t = 0: merged, never an R/F pair
    poses[:, 1] = _beside(glare, 1, 0.006, 0.4)
    # 2: put down at 3 s (the reflections learned) with R 10 mm from the LED-like dot
    poses[int(3 * FPS) :, 2] = _beside(dot, 0, 0.010, 2.0)
    put[2] = 3.0
    # 3: F 9 mm from the streak's centre, from t = 0
    poses[:, 3] = _beside(streak, 1, 0.009, -1.2)
    # 4: at the arena's corner (vignetting, the window's light), from t = 0
    poses[:, 4] = [0.70, -0.70, 2.3]
    # 5: C always covered: anonymous from its first frame, never identified
    # 6: drives up to the second dot at 0.1 m/s and stops at 4 s, F 5 mm from it
    stop = _beside(dot2, 1, 0.005, -2.6)
    head = np.array([np.cos(stop[2]), np.sin(stop[2])])
    k_stop = int(4 * FPS)
    dist = np.clip((k_stop - np.arange(T)) / FPS, 0, None) * 0.1
    poses[:, 6, :2] = stop[:2] - dist[:, None] * head
    poses[:, 6, 2] = stop[2]
    # 7: picked up at 2 s, put down elsewhere at 3.5 s, still
    # 8: in the open from 1 s
    free = _open_places(spots, poses, n_places=4)
    poses[:, 0] = [*free[0], 0.3]
    poses[:, 5] = [*free[1], -2.0]
    poses[: int(2 * FPS), 7] = [*free[2], 1.0]
    poses[int(3.5 * FPS) :, 7] = [free[2][0] + 0.12, free[2][1], -0.5]
    put[7] = 3.5
    poses[int(1 * FPS) :, 8] = [*free[3], 2.8]
    put[8] = 1.0
    trk = Tracker(model, codes, list(range(1, n + 1)), BIT, fps=FPS, exposure=0.008)
    readable = np.ones(n, dtype=bool)
    readable[5] = False
    return cam, trk, poses, t, put, readable


def _open_places(spots: np.ndarray, poses: np.ndarray, n_places: int) -> list[np.ndarray]:
    """Places 0.15 m or more from every reflection and every robot's path, on a grid."""
    g = np.linspace(-0.55, 0.55, 9)
    cand = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    taken = poses[:, :, :2].reshape(-1, 2)
    taken = taken[np.all(np.isfinite(taken), axis=1)]
    out: list[np.ndarray] = []
    for c in cand:
        others = np.concatenate([spots, taken, np.array(out).reshape(-1, 2) + [0.0, 0.0]])
        near_extra = [c + [0.12, 0.0]]  # room for robot 7's second place
        if (
            np.linalg.norm(others - c, axis=1).min() > 0.15
            and np.linalg.norm(others - near_extra[0], axis=1).min() > 0.12
        ):
            out.append(c)
        if len(out) == n_places:
            break
    assert len(out) == n_places
    return out


@pytest.fixture(scope="module")
def run():
    cam, trk, poses, t, put, readable = scenario()
    rows = []
    for k in range(t.size):
        frame = cam.capture(poses[k], t[k], k)
        if frame is None:
            continue
        out = trk.process(frame)
        rows.append((k, poses[k], out))
    return cam, trk, poses, t, put, readable, rows


def status(out, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Per robot (n,): identified (its locked, valid row detected within the last 0.15 s,
    within TOL), anonymous (an anonymous row within TOL); and the number of wrong rows (a
    locked row detected in this frame nearer another robot, or more than 45 mm off its own)."""
    n = truth.shape[0]
    present = np.all(np.isfinite(truth), axis=1)
    ident = np.zeros(n, dtype=bool)
    wrong = 0
    for j, rid in enumerate(out.ids):
        if rid < 1 or not out.locked[j] or not out.valid[j]:
            continue
        i = rid - 1
        d = np.linalg.norm(truth[:, :2] - out.poses[j, :2], axis=1)
        d[~present] = np.inf
        if out.age[j] == 0 and (np.argmin(d) != i or d[i] > 0.045):
            wrong += 1  # detected in this frame, and not that robot
        elif out.age[j] <= 0.15 and d[i] < TOL:
            ident[i] = True
    anon = np.zeros(n, dtype=bool)
    if len(out.anonymous):
        d = np.linalg.norm(truth[:, None, :2] - out.anonymous[None, :, :2], axis=2)
        anon = present & (d.min(axis=1) < TOL)
    return ident, anon, wrong


def test_scenario_puts_robots_where_it_says(run):
    cam, trk, poses, t, put, readable, rows = run
    spots = cam.render_model.pixels_to_arena(cam._realistic.hot_spot_centres)
    leds = led_positions(poses[-1])  # (n, 3, 2)
    # robot 1's F LED 6 mm from the glare patch, robot 2's R 10 mm from the dot, robot 6 stopped
    # with F 5 mm from the second dot
    assert np.linalg.norm(leds[1, 1] - spots[1]) == pytest.approx(0.006, abs=1e-9)
    assert np.linalg.norm(leds[2, 0] - spots[0]) == pytest.approx(0.010, abs=1e-9)
    assert np.linalg.norm(leds[6, 1] - spots[2]) == pytest.approx(0.005, abs=1e-9)
    speed = np.linalg.norm(np.diff(poses[:, 6, :2], axis=0), axis=1) * FPS
    assert speed.max() == pytest.approx(0.1, rel=1e-6) and speed[int(4 * FPS) :].max() == 0
    # every robot 9 cm or more from every other (no overlap) in every frame
    d = np.linalg.norm(poses[:, :, None, :2] - poses[:, None, :, :2], axis=3)
    d[:, np.arange(9), np.arange(9)] = np.inf
    assert np.nanmin(d) > 0.09
    assert cam.profile.hot_spots == 5 and len(rows) < t.size  # frames were dropped


def test_every_robot_is_identified_or_anonymous_in_every_frame(run):
    cam, trk, poses, t, put, readable, rows = run
    n = poses.shape[1]
    missing = np.zeros(n, dtype=int)
    frames = np.zeros(n, dtype=int)
    wrong = 0
    for k, truth, out in rows:
        ident, anon, bad = status(out, truth)
        wrong += bad
        present = np.all(np.isfinite(truth), axis=1)
        judged = present & (t[k] >= put + WARM)
        frames += judged
        missing += judged & ~(ident | anon)
    print(f"\nframes judged per robot {frames.tolist()}, missing {missing.tolist()}, wrong {wrong}")
    assert wrong == 0
    assert frames.min() >= 100
    assert missing.tolist() == [0] * n


def test_every_readable_robot_is_identified_within_4_s(run):
    cam, trk, poses, t, put, readable, rows = run
    n = poses.shape[1]
    first = np.full(n, np.nan)
    after = np.zeros(n, dtype=int)
    judged = np.zeros(n, dtype=int)
    for k, truth, out in rows:
        ident, _, _ = status(out, truth)
        new = ident & np.isnan(first) & (t[k] >= put)
        first[new] = t[k]
        late = np.isfinite(first) & np.all(np.isfinite(truth), axis=1)
        judged += late
        after += late & ident
    took = first - put
    print(f"\nidentified after being put down (s): {np.round(took, 2).tolist()}")
    assert np.all(took[readable] <= 4.0), took
    assert np.isnan(took[~readable]).all()  # C covered: never identified, never guessed
    # once identified, identified in nearly every frame (the rest: anonymous, judged above)
    assert np.all(after[readable] >= 0.95 * judged[readable]), (after, judged)


def test_no_hot_spot_is_learned_on_a_robot_led(run):
    cam, trk, poses, t, put, readable, rows = run
    leds = led_positions(poses[-1]).reshape(-1, 2)
    spots = trk.hot_spots.spots
    truth = cam.render_model.pixels_to_arena(cam._realistic.hot_spot_centres)
    d = np.linalg.norm(spots[:, None] - leds[None], axis=2).min(axis=1)
    refl = np.linalg.norm(spots[:, None] - truth[None], axis=2).min(axis=1)
    print(f"\nlearned spots {len(spots)}; nearest to a robot LED (mm) "
          f"{np.round(1e3 * d, 1).tolist()}, to a reflection "
          f"{np.round(1e3 * refl, 1).tolist()}")  # fmt: skip
    assert len(spots) >= 2  # the reflections away from robots are learned
    # a learned spot is a reflection (robot 6 stands with F 5 mm from one), or far from LEDs
    assert np.all((refl < 0.003) | (d > 0.008))
    # the LED-like dot beside robot 2 stays learned (its own blob, R a blob of its own)
    assert np.linalg.norm(spots - truth[0], axis=1).min() < 0.003


def test_an_led_pulling_a_reflection_to_itself_outside_the_zone_is_unknown():
    """Paper show seed 8 (full loop, realistic camera): a robot's C stood 14 mm from a glare
    spot whose zone reached ~11 mm. Lit, C merged with it into one blob 3.6 mm from C's place
    (C much the brighter): the spot's own blob (hot, so never C), and C's place outside the
    zone read as off: a contradiction of the robot's code, suspect for good, its goal dropped.
    A place within led_margin of a spot's own blob pulled off it is unknown now."""
    hs = HotSpots()
    spot = np.array([-0.072, -0.402])
    glare = np.array([[1e-6, 1e-6, 0.0]])  # 1 mm sigma: the zone reaches 3 x 1 + 8 = 11 mm
    for k in range(70):
        hs.update(k / FPS, spot[None], np.ones(1, bool), np.zeros(1, bool), glare)
    c_place = spot + [0.0143, 0.0]
    assert not hs.in_zone(c_place[None])[0]
    merged = c_place - [0.0036, 0.0]  # 10.7 mm off the spot, inside the zone
    assert hs.match(merged[None]).tolist() == [True]
    assert hs.masked(c_place[None]).tolist() == [True]
    # C off: the reflection alone on its spot, C's place readable (off)
    assert hs.match(spot[None]).tolist() == [True]
    assert hs.masked(c_place[None]).tolist() == [False]
    # a place far from the pulled blob stays readable
    hs.match(merged[None])
    assert hs.masked(np.array([spot + [0.0, 0.03]])).tolist() == [False]


def test_a_light_beside_a_reflection_is_not_the_reflection():
    """HotSpots.match: per learned spot only the blob nearest to it is hot; another blob in
    its zone (a robot's LED 10 mm from a glare patch whose zone reaches 20 mm) is not. C is
    unknown (masked) in a zone when the spot's own blob is missing or pulled off it, and
    always in the bright core of a spot larger than an LED's blob (paper show seed 16)."""
    hs = HotSpots()
    spot = np.array([0.1, 0.2])
    glare = np.array([[16e-6, 16e-6, 0.0]])  # 4 mm sigma: the zone reaches 3 x 4 + 8 = 20 mm
    for k in range(70):
        hs.update(k / FPS, spot[None], np.ones(1, bool), np.zeros(1, bool), glare)
    led = spot + [0.010, 0.0]
    place = spot + [0.0, 0.012]  # a C place in the zone
    assert hs.in_zone(np.array([led, place])).tolist() == [True, True]
    assert hs.match(np.array([spot, led])).tolist() == [True, False]
    # the reflection alone on its spot, but larger than an LED: a lit C merged into it need
    # not move its blob (the detector splits a glare patch into cores; seed 16 had a lit C
    # 17 mm inside a 60 mm zone and the patch's blob 1.1 mm off its spot), so C is unknown
    assert hs.masked(place[None]).tolist() == [True]
    # ... within its bright core (2 sigma + led_margin = 16 mm); at 18 mm, still in the zone,
    # a lit LED keeps a core of its own (paper seed 6), and a C missing there is off
    outer = spot + [0.0, 0.018]
    assert hs.in_zone(outer[None]).tolist() == [True]
    hs.match(np.array([spot, led]))
    assert hs.masked(outer[None]).tolist() == [False]

    # a dot no larger than an LED's blob (1.5 mm sigma: 3 x 1.5 <= led_margin, the zone
    # reaches 12.5 mm) vouches, while its blob sits clean on it, that nothing merged
    hs = HotSpots()
    dot = np.array([[2.25e-6, 2.25e-6, 0.0]])
    for k in range(70):
        hs.update(k / FPS, spot[None], np.ones(1, bool), np.zeros(1, bool), dot)
    place = spot + [0.0, 0.010]
    led = spot + [0.011, 0.0]
    assert hs.in_zone(np.array([led, place])).tolist() == [True, True]
    assert hs.match(np.array([spot, led])).tolist() == [True, False]
    assert hs.masked(place[None]).tolist() == [False]  # the reflection alone on its spot
    # the LED merged into the reflection: one blob, pulled 4 mm off the spot: hot, and a C
    # place in the zone is unknown
    merged = spot + [0.004, 0.0]
    assert hs.match(merged[None]).tolist() == [True]
    assert hs.masked(place[None]).tolist() == [True]
    # no blob at all there this frame: unknown too
    assert hs.match(np.zeros((0, 2))).tolist() == []
    assert hs.masked(place[None]).tolist() == [True]
