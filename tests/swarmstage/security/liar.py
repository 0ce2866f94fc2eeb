"""A sender of well-formed lies on the open bus, as its own process
(tests/swarmstage/security/test_lies.py):

    python liar.py MODE ENDPOINT ARENA SECONDS

MODE: "clock" (ticks far ahead, times of 1e300 and -5 s), "stopped" (the show state saying
the show is stopped), "started" (the show state saying the operator started a step), "poses"
(random positions for robots 1..6). Prints one JSON line: how many it sent.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import zenoh

from swarmstage.messages import ClockMsg, PosesMsg, ShowReply


def main() -> None:
    mode, endpoint, arena, seconds = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("connect/endpoints", json.dumps([endpoint]))
    rng = np.random.default_rng(7)
    base = f"swarmstage/{arena}"
    sent = 0
    with zenoh.open(c) as session:
        time.sleep(0.5)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if mode == "clock":
                lies = [
                    ClockMsg(10**9 + sent, 1e8, 0.1, 10**9),
                    ClockMsg(sent, 1e300, 0.1, 0),
                    ClockMsg(sent, -5.0, 0.1, 0),
                ]
                for msg in lies:
                    session.put(f"{base}/clock", msg.encode())
            elif mode in ("stopped", "started"):
                msg = (
                    ShowReply(True, "stopped", step=1, steps=5, message="stop")
                    if mode == "stopped"
                    else ShowReply(True, "moving", step=2, steps=5, message="next")
                )
                session.put(f"{base}/show/state", msg.encode())
            elif mode == "poses":
                n = 6
                msg = PosesMsg(
                    int(rng.integers(0, 2**31)), float(rng.uniform(0, 100)), np.arange(1, n + 1),
                    np.column_stack([rng.uniform(-0.7, 0.7, (n, 2)), rng.uniform(-3, 3, n)]),
                    np.zeros(n), np.ones(n, bool), np.ones(n, bool),
                )  # fmt: skip
                session.put(f"{base}/poses", msg.encode())
            sent += 1
            time.sleep(0.02)
    print(json.dumps({"mode": mode, "sent": sent}), flush=True)


if __name__ == "__main__":
    main()
