"""The simulator's camera frames on the bus (swarmstage.nodes.sim_node.FramePayload): rendered
in place into the payload, sent through an explicit zenoh SHM buffer (or a plain put), decoded
by a subscriber in another session as the FrameMsg the tracker node reads."""

from __future__ import annotations

import time

import numpy as np
import pytest

from swarmstage.bus import keys, loopback_endpoint, open_session
from swarmstage.config import load_bus
from swarmstage.messages import FrameMsg
from swarmstage.node import Node
from swarmstage.nodes.sim_node import FramePayload


@pytest.mark.parametrize("shared_memory", [True, False])
def test_frames_rendered_into_the_payload_reach_a_subscriber(shared_memory):
    bus, k = load_bus(), keys("unit")
    endpoint = loopback_endpoint()
    payload = FramePayload(1301, 977, shared_memory=shared_memory)  # odd sizes on purpose
    rng = np.random.default_rng(0)
    sent = []
    got: list[FrameMsg] = []
    with open_session(bus, "listen", endpoint) as a, open_session(bus, "connect", endpoint) as b:
        sim, tracker = Node("sim", a, k), Node("tracker", b, k)
        tracker.subscribe(k.frame, FrameMsg, got.append)
        assert sim.wait_matched(k.frame, 10.0)
        deadline = time.monotonic() + 20.0
        for index in range(3):
            image = rng.integers(0, 256, (977, 1301), dtype=np.uint8)
            payload.image[...] = image  # what the camera renders in place
            sim.publish(k.frame, payload.stamp(index, 0.5 + index / 30))
            sent.append(image)
            while len(got) <= index and time.monotonic() < deadline:
                tracker.spin_once(0.05)
        sim.close()
        tracker.close()
    assert [m.frame for m in got] == [0, 1, 2]
    assert [m.stamp for m in got] == [0.5, 0.5 + 1 / 30, 0.5 + 2 / 30]
    for msg, image in zip(got, sent, strict=True):
        assert msg.image.shape == (977, 1301) and np.array_equal(msg.image, image)
    assert (payload.shm_puts, payload.plain_puts) == ((3, 0) if shared_memory else (0, 3))
    # the payload is the FrameMsg wire format
    again = FrameMsg.decode(bytes(payload.payload))
    assert again.frame == 2 and np.array_equal(again.image, sent[-1])
