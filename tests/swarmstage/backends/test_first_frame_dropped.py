"""The first camera frames of a run dropped (the realistic profile drops bursts, the first
frames too): the warm-up captures until the camera delivers one, and the run goes on. Campaign
seed 0, episode 167 crashed there: its first tick named frame -1."""

from __future__ import annotations

import pytest

import swarmstage.backends.sim as sim_backend
from swarmstage.backends.sim import run_full
from swarmstage.bus import loopback_endpoint
from swarmstage.nodes.sim_node import WARM_UP_CAPTURES
from swarmstage.shows import load_show
from swarmstage.simulation import SimOptions


def test_a_run_whose_first_frames_are_dropped_starts(epuck, monkeypatch):
    made = []

    def dropping(stack, options):
        camera = real(stack, options)
        camera.drop_frames = frozenset({0, 1, 2})
        made.append(camera)
        return camera

    real = sim_backend.sim_camera
    monkeypatch.setattr(sim_backend, "sim_camera", dropping)
    show = load_show("paper", robots=4)
    result = run_full(
        epuck, show, 4, SimOptions(seed=3, duration=2.0), endpoint=loopback_endpoint()
    )
    assert made and made[0].dropped >= 3
    assert result.sim_time >= 1.9
    assert result.trace["t"].size >= 19  # every tick ran
    assert result.contacts == 0


def test_a_camera_that_delivers_nothing_is_a_clear_error(epuck, monkeypatch):
    def blind(stack, options):
        camera = real(stack, options)
        camera.drop_frames = frozenset(range(WARM_UP_CAPTURES + 5))
        return camera

    real = sim_backend.sim_camera
    monkeypatch.setattr(sim_backend, "sim_camera", blind)
    show = load_show("paper", robots=4)
    with pytest.raises(RuntimeError, match="camera delivered none of the first"):
        run_full(epuck, show, 4, SimOptions(seed=3, duration=2.0), endpoint=loopback_endpoint())
