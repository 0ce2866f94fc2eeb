"""Issue 17, campaign episode 6's squeeze in the ideal loop (deterministic): a packed disk of
robots holds its pattern while an intruder that does not react (0.04-0.10 m/s, radius 0.03-0.06
m) walks through it on a random line. Prints per trial the intruder contacts with robots that
could move, the least clearance to them, and the robot contacts; then the totals.

    .venv/bin/python scripts/intruder_crowd.py [--trials 20] [--robots 15] [--seed 0]
    PYTHONPATH=/tmp/old .venv/bin/python /tmp/old/scripts/intruder_crowd.py   # another commit

Run it from another worktree (``git worktree add --detach /tmp/old REV``) to compare commits.

On f30af8d, ``--trials 40 --seed 1``: 15 robots (disk 0.285 m): 5 of 40 crossings touch a robot
(8 contacts, worst -79.9 mm) and 3 robot contacts; 24 robots (0.345 m): 8 of 40 (13 contacts,
worst -87.3 mm), 10 robot contacts.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def show_text(n: int, radius: float) -> str:
    return f"""name = "crowd hold"
robots = {n}
[[step]]
name = "disk"
hold = 60.0
  [[step.pattern]]
  shape = "disk"
  center = [0.0, 0.0]
  radius = {radius:.4f}
  color = [200, 80, 40]
"""


def main() -> None:
    from planner import patterns as P
    from simrobots.intruders import Intruder
    from swarmstage.campaign.episodes import _fits
    from swarmstage.config import load_robot_type
    from swarmstage.ideal_loop import run_ideal
    from swarmstage.shows import load_show
    from swarmstage.simulation import SimOptions

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=20)
    p.add_argument("--robots", type=int, default=15)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    robot = load_robot_type("epuck")
    radius = 0.075
    while not _fits((P.disk((0.0, 0.0), radius, (0, 0, 0)),), a.robots, 0):
        radius *= 1.1
    rng = np.random.default_rng(a.seed)
    totals = {"contacts": 0, "intruder": 0, "trials_hit": 0}
    worst = math.inf
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "crowd.toml"
        path.write_text(show_text(a.robots, radius))
        show = load_show(path, robots=a.robots)
        for trial in range(a.trials):
            heading = rng.uniform(-math.pi, math.pi)
            offset = rng.uniform(-0.6, 0.6) * radius
            speed = rng.uniform(0.04, 0.10)
            r_int = rng.uniform(0.03, 0.06)
            d = np.array([math.cos(heading), math.sin(heading)])
            mid = offset * np.array([-d[1], d[0]])
            reach = 0.7
            start, end = mid - reach * d, mid + reach * d
            t0 = 10.0
            t1 = t0 + 2 * reach / speed
            walk = Intruder(t0, t1, tuple(start), tuple(end), r_int)
            opts = SimOptions(seed=a.seed * 1000 + trial, intruders=(walk,), duration=t1 + 1.0)
            result = run_ideal(robot, show, a.robots, opts)
            ob = result.extra.get("obstacles") or {}
            contacts = int(result.contacts)
            hit = int(ob.get("intruder_contacts", 0))
            clear = float(ob.get("min_intruder_clearance") or math.nan)
            worst = min(worst, clear)
            totals["intruder"] += hit
            totals["trials_hit"] += hit > 0
            totals["contacts"] += max(contacts, 0)
            print(
                f"trial {trial:2d} heading {heading:+.2f} offset {offset:+.3f} m "
                f"speed {speed:.3f} m/s r {r_int:.3f} m: intruder contacts {hit}, "
                f"min clearance {clear * 1000:+.1f} mm, robot contacts {contacts}",
                flush=True,
            )
    print(
        f"disk radius {radius:.3f} m, {a.robots} robots, {a.trials} trials: "
        f"{totals['trials_hit']} trials with intruder contacts ({totals['intruder']} contacts), "
        f"worst clearance {worst * 1000:+.1f} mm, robot contacts {totals['contacts']}"
    )


if __name__ == "__main__":
    main()
