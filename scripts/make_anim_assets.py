"""Draw the assets of the built-in ``animated`` show (docs/architecture.md section 12).

    .venv/bin/python scripts/make_anim_assets.py [--out config/shows/assets] [--frames 10]

writes, procedurally with OpenCV (deterministic, so the files only change when this script does):

- ``walk/000.png`` .. : a walking figure, white on black masks (thick limbs, a head, a torso),
  one step in place over ``--frames`` frames (the silhouette repeats after a step, so the
  sequence loops); read with threshold 127.
- ``walk.gif``: the same frames as one animated GIF, black and white (the PNG masks at threshold
  127, no dithering: the same outlines).
- ``flower.png``: a colour drawing on white: a yellow centre, a ring of red petals, a green stem
  with two leaves and a blue pot -- four colour regions separated by white gaps (read with
  ``colors = "image"``).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import cv2
import numpy as np

WALK_SIZE = (240, 320)  # width, height px
FLOWER_SIZE = 512

# the figure, px (image coordinates: x right, y down; the figure faces +x)
HEAD = (120, 54)  # overlapping the torso's top: one outline
HEAD_RADIUS = 25
SHOULDER = (120, 92)
HIP = (120, 176)
TORSO_WIDTH = 36
THIGH, SHIN, FOOT = 64, 62, 26
UPPER_ARM, FOREARM = 48, 44
LEG_WIDTH, ARM_WIDTH = 22, 17
HIP_SWING = math.radians(28)  # thigh swing either side of vertical
ARM_SWING = math.radians(30)


def _limb(start: np.ndarray, angle: float, length: float) -> np.ndarray:
    """The end of a limb from ``start`` at ``angle`` rad from straight down, forward positive."""
    return start + length * np.array([math.sin(angle), math.cos(angle)])


def _pt(p: np.ndarray) -> tuple[int, int]:
    return int(round(p[0])), int(round(p[1]))


def walk_frame(phase: float) -> np.ndarray:
    """(h, w) uint8 mask of the figure at gait phase ``phase`` rad (2 pi: a cycle, two steps)."""
    w, h = WALK_SIZE
    img = np.zeros((h, w), np.uint8)
    bob = 4.0 * math.cos(2.0 * phase)  # the body is highest when the legs pass each other
    hip = np.array(HIP, float) + (0.0, bob)
    shoulder = np.array(SHOULDER, float) + (0.0, bob)
    head = np.array(HEAD, float) + (0.0, bob)
    for side in (0.0, math.pi):
        p = phase + side
        thigh = HIP_SWING * math.sin(p)
        # the knee bends most in the swing, when the leg comes forward
        knee_flex = math.radians(6 + 50 * max(0.0, math.cos(p)) ** 2)
        knee = _limb(hip, thigh, THIGH)
        ankle = _limb(knee, thigh - knee_flex, SHIN)
        toe = ankle + (FOOT, 0.0)
        for a, b in ((hip, knee), (knee, ankle), (ankle, toe)):
            cv2.line(img, _pt(a), _pt(b), 255, LEG_WIDTH, cv2.LINE_AA)
        # the arm swings against the leg on its side
        upper = -ARM_SWING * math.sin(p)
        elbow = _limb(shoulder, upper, UPPER_ARM)
        hand = _limb(elbow, upper + math.radians(25 + 15 * math.sin(p)), FOREARM)
        for a, b in ((shoulder, elbow), (elbow, hand)):
            cv2.line(img, _pt(a), _pt(b), 255, ARM_WIDTH, cv2.LINE_AA)
    cv2.line(img, _pt(shoulder), _pt(hip), 255, TORSO_WIDTH, cv2.LINE_AA)
    cv2.circle(img, _pt(head), HEAD_RADIUS, 255, -1, cv2.LINE_AA)
    return img


def flower() -> np.ndarray:
    """(512, 512, 3) uint8 BGR: the colour drawing (white background)."""
    s = FLOWER_SIZE
    img = np.full((s, s, 3), 255, np.uint8)
    yellow, red, green, blue = (0, 200, 255), (40, 40, 220), (60, 170, 40), (200, 90, 30)
    white = (255, 255, 255)
    centre = (256, 170)
    # stem and leaves first: the petals' white halo cuts them off below the head
    cv2.line(img, (256, 240), (256, 424), green, 28, cv2.LINE_AA)
    cv2.ellipse(img, (308, 392), (54, 22), -30, 0, 360, green, -1, cv2.LINE_AA)
    cv2.ellipse(img, (204, 378), (48, 20), 30, 0, 360, green, -1, cv2.LINE_AA)
    # six petals overlapping their neighbours: one red region around the centre
    petals = []
    for k in range(6):
        phi = math.pi / 2 + k * math.pi / 3
        c = (
            int(round(centre[0] + 100 * math.cos(phi))),
            int(round(centre[1] - 100 * math.sin(phi))),
        )
        petals.append((c, -math.degrees(phi)))
    for c, angle in petals:  # a white halo 12 px wide keeps the petals off the stem and leaves
        cv2.ellipse(img, c, (72, 64), angle, 0, 360, white, -1, cv2.LINE_AA)
    for c, angle in petals:
        cv2.ellipse(img, c, (60, 52), angle, 0, 360, red, -1, cv2.LINE_AA)
    cv2.circle(img, centre, 68, white, -1, cv2.LINE_AA)
    cv2.circle(img, centre, 54, yellow, -1, cv2.LINE_AA)
    pot = np.array([[168, 436], [344, 436], [320, 500], [192, 500]], np.int32)
    cv2.fillPoly(img, [pot], blue, cv2.LINE_AA)
    return img


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--out", type=Path, default=Path(__file__).parent.parent / "config/shows/assets"
    )
    ap.add_argument("--frames", type=int, default=10)
    args = ap.parse_args()
    walk = args.out / "walk"
    walk.mkdir(parents=True, exist_ok=True)
    for old in walk.glob("*.png"):
        old.unlink()
    # a silhouette repeats after one step (the legs look alike): the frames span half a gait
    # cycle, so frame N would equal frame 0 and the sequence loops
    frames = [walk_frame(math.pi * k / args.frames) for k in range(args.frames)]
    for k, f in enumerate(frames):
        cv2.imwrite(str(walk / f"{k:03d}.png"), f)
    anim = cv2.Animation()
    # the GIF holds the masks as read at threshold 127 (a GIF palette would shift the grey
    # edge pixels), so that it gives exactly the PNG frames' outlines
    anim.frames = [
        cv2.cvtColor(np.where(f > 127, 255, 0).astype(np.uint8), cv2.COLOR_GRAY2BGR) for f in frames
    ]
    anim.durations = [100] * len(frames)
    if not cv2.imwriteanimation(str(args.out / "walk.gif"), anim, [cv2.IMWRITE_GIF_DITHER, -1]):
        raise SystemExit("OpenCV could not write the GIF")
    cv2.imwrite(str(args.out / "flower.png"), flower())
    print(f"wrote {len(frames)} walk frames, walk.gif and flower.png to {args.out}")


if __name__ == "__main__":
    main()
