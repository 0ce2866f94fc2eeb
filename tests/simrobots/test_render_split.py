"""The realistic renderer finishing a frame's blocks in two halves on two threads draws the same
frame as on one: every step after the exposure is per pixel or per 8x8 block (JPEG too). Both
ways the second half goes are checked: drawn by the helper thread, or by the rendering thread
when the helper has not started."""

from __future__ import annotations

from concurrent.futures import Future

import numpy as np
import pytest

from simrobots.camera import SimCamera
from simrobots.camera_effects import RealisticRenderer, realistic
from swarmstage.bench.tracker import fleet_trajectories, scaled_camera
from swarmstage.config import load_arena
from tracker.camera_model import CameraModel
from tracker.ledcode import codes_as_arrays, generate_codebook


@pytest.mark.parametrize(("robots", "scale"), [(30, 1.0), (200, 2.886751345948129)])
def test_two_halves_draw_the_frame_of_one(robots, scale):
    model = CameraModel(scaled_camera(load_arena().camera, scale))
    codes = codes_as_arrays(generate_codebook(robots))
    t = np.arange(8) / 30.0
    poses = fleet_trajectories(robots, t, seed=1, radius=0.02, v_max=0.05, extent=0.6 * scale)

    class Now:
        """An executor that runs a task at once: the helper draws the second half."""

        def submit(self, fn):  # noqa: ANN001, ANN202
            done = Future()
            done.set_result(fn())
            return done

    class Never:
        """An executor that never runs a task: this thread draws both halves."""

        def submit(self, fn):  # noqa: ANN001, ANN202, ARG002
            return Future()

    def frames(split_blocks: int, helper=None) -> tuple[list[np.ndarray], list[int]]:  # noqa: ANN001
        cam = SimCamera(model, codes, 1 / 15, seed=4, profile=realistic())
        renderer = cam._realistic
        renderer.split_blocks = split_blocks
        if helper is not None:
            renderer._helper = lambda: helper
        out = np.empty((model.height, model.width), np.uint8)
        got = []
        for k in range(t.size):
            if k % 2:
                cam.prepare(out, kept=True)  # as the simulator: a kept buffer, prepared
            got.append(cam.render(poses[k], t[k], out=out).copy())
        return got, renderer.split_frames

    one, split = frames(1 << 40)
    assert split == [0, 0]
    assert RealisticRenderer.SPLIT_PROBE == 6  # the first 6 frames split, the next 6 not
    for helper in (None, Now(), Never()):
        two, split = frames(64, helper)  # any frame with two mosaic rows of blocks splits
        if helper is None:
            assert sum(split) == 6
        elif isinstance(helper, Now):  # the helper draws every second half
            assert split == [0, 6]
        else:  # the helper never starts: this thread draws the second halves
            assert split == [6, 0]
        for a, b in zip(one, two, strict=True):
            np.testing.assert_array_equal(a, b)
    assert max(int(f.max()) for f in one) == 255  # saturated LEDs are in the frames
    assert sum(int((f != one[0]).sum()) for f in one[1:]) > 0  # and they move


def test_the_faster_way_is_kept_until_the_next_trial():
    model = CameraModel(load_arena().camera)
    cam = SimCamera(model, codes_as_arrays(generate_codebook(4)), 1 / 15, profile=realistic())
    r = cam._realistic
    probe, cycle = RealisticRenderer.SPLIT_PROBE, RealisticRenderer.SPLIT_CYCLE
    for split_ms, one_ms in ((9.0, 7.0), (5.0, 7.0)):
        ways = []
        for _ in range(cycle):
            way = r._split_choice()
            ways.append(way)
            r._split_times[way].append((split_ms if way else one_ms) * 1e-3)
        assert ways[:probe] == [True] * probe and ways[probe : 2 * probe] == [False] * probe
        assert set(ways[2 * probe :]) == {split_ms < one_ms}
