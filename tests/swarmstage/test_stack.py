"""The one stack: what a sim stack and a lab stack are built from, the tracker's validation
naming the file, the arguments that rebuild a stack in a node process, show requests."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from swarmstage.config import ArenaFile, ConfigError, FleetConfig, RobotEntry, load_arena
from swarmstage.lab_config import load_lab
from swarmstage.shows import load_show
from swarmstage.stack import Stack, check_tracking, make_tracker
from tests.swarmstage.recordings import fleet_on_a_ring

ROOT = Path(__file__).resolve().parents[2]

RING = """
name = "big_ring"
robots = 10
[[step]]
name = "ring"
hold = 1.0
  [[step.pattern]]
  shape = "ring"
  center = [0.0, 0.0]
  r_inner = 0.5
  r_outer = 0.7
  color = [0, 0, 255]
"""


def test_sim_stack(epuck):
    show = load_show("paper", robots=14)
    stack = Stack.for_sim(epuck, show, 14, seed=3)
    assert stack.backend == "sim" and stack.lockstep and stack.switch_interval is None
    assert stack.endpoint == "tcp/127.0.0.1:7447"  # config/bus.toml's bus.listen
    assert stack.ids.tolist() == list(range(1, 15)) and stack.fleet_source == "<generated codebook>"
    # the camera grows with the scaled arena: the tracker sees what the simulator renders
    assert stack.arena.camera.width == round(1280 * show.scale)
    assert stack.arena.arena == show.arena
    args = stack.process_args()
    assert args[:2] == ["--endpoint", "tcp/127.0.0.1:7447"] and "--lockstep" in args
    assert args[args.index("--robots") + 1] == "14" and args[args.index("--seed") + 1] == "3"
    tracker = make_tracker(stack.fleet, stack.arena)
    assert tracker.ids.tolist() == stack.ids.tolist()
    with pytest.raises(ValueError, match="no node 'bogus'"):
        stack.node("bogus")
    assert stack.load_request(RING).name == "big_ring"


def test_lab_stack(tmp_path):
    rec = fleet_on_a_ring(tmp_path / "rec", 2)
    lab = tmp_path / "lab.toml"
    lab.write_text(
        f'[lab]\nshow = "paper"\n[camera]\nsource = "{rec}"\n[radio]\nport = "loop://"\n'
    )
    stack = Stack.for_lab(load_lab(lab), endpoint="tcp/127.0.0.1:9")
    assert stack.backend == "lab" and not stack.lockstep and stack.switch_interval == 0.001
    assert stack.process_args() == ["--endpoint", "tcp/127.0.0.1:9", "--config", str(lab)]
    assert stack.pose_timeout == 0.5 and stack.fleet_source.endswith("config/fleet.toml")
    # the lab cannot grow its arena: a show for more robots than drawn must still fit it
    with pytest.raises(ConfigError, match="no longer fits the 1.5 x 1.5 m arena"):
        dataclasses.replace(stack, fleet=_fleet(40)).load_request(RING)


def _fleet(n: int) -> FleetConfig:
    from tracker.ledcode import generate_codebook

    codes = generate_codebook(n)
    return FleetConfig(
        0.0666667, tuple(RobotEntry(i + 1, "epuck", i + 1, c) for i, c in enumerate(codes))
    )


def test_tracker_checks_name_the_file():
    fleet = _fleet(3)
    twin = dataclasses.replace(fleet.robots[1], code=fleet.robots[0].code)
    bad = dataclasses.replace(fleet, robots=(fleet.robots[0], twin, fleet.robots[2]))
    arena = load_arena()
    with pytest.raises(ConfigError, match=r"^my/fleet.toml: robot codes: .*duplicate"):
        check_tracking(bad, arena, fleet_source="my/fleet.toml")
    big = ArenaFile(dataclasses.replace(arena.arena, size=np.array([9.0, 9.0])), arena.camera)
    with pytest.raises(ConfigError, match=r"^my/arena.toml: camera: .*outside the 1280x1024"):
        make_tracker(fleet, big, arena_source="my/arena.toml")
