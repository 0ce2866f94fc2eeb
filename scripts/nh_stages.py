"""The NH-ORCA kernel's stages one by one on a warm tick of the bench's moving crowd (issue 21):
planner.orca_kernel's neighbour_table, tracking_eps, step (P_AHV and the linear programs) and
unicycle_controls, each timed alone (best of --repeat) on the state Planner.step handed to
nh_orca on tick --tick, beside RVO2's do_step on the same state. Usage:
python scripts/nh_stages.py 10000 [--tick 10] [--repeat 7]"""

from __future__ import annotations

import argparse
import time

import numpy as np

from planner import nhorca
from planner import orca_kernel as K
from planner.nhorca import polygon_table
from planner.obstacles import as_obstacle_set
from planner.orca import obstacle_args
from planner.tracking import angular_limit
from swarmstage.bench.avoidance import rvo_simulator, unicycle
from swarmstage.bench.planner import crowd_planner
from swarmstage.config import load_robot_type


def best(f, repeat: int) -> float:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        out.append(time.perf_counter() - t0)
    return min(out) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("n", type=int)
    ap.add_argument("--tick", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    robot = load_robot_type("epuck")
    n = args.n
    poses, planner = crowd_planner(n, robot)
    seen: dict = {}
    real = nhorca.nh_orca

    def spy(poses_, vel_, pref_, *a, **k):
        seen.update(poses=poses_.copy(), vel=vel_.copy(), pref=pref_.copy(), static=k["static"])
        return real(poses_, vel_, pref_, *a, **k)

    import planner.planner as pp

    pp.nh_orca = spy
    for tick in range(args.tick + 1):
        cmds = planner.step(poses, tick * robot.control_period)
        poses = unicycle(poses, cmds.v, cmds.w, robot.control_period)
    pp.nh_orca = real
    pos = np.ascontiguousarray(seen["poses"][:, :2])
    heading = np.ascontiguousarray(seen["poses"][:, 2])
    vel, pref = seen["vel"], seen["pref"]
    static = np.ascontiguousarray(seen["static"], bool)
    m = int(robot.max_neighbors)
    idx = np.empty((n, m), np.int64)
    d2 = np.empty((n, m))
    cnt = np.empty(n, np.int64)
    obst = obstacle_args(as_obstacle_set(()))
    mp, mv, mr = np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
    table = polygon_table(robot, vertices=16)
    eps = np.empty(n)
    result = np.empty((n, 2))
    fb = np.empty(n, bool)
    v = np.empty(n)
    w = np.empty(n)
    radii = np.full(n, robot.radius)
    line_radius = np.full(n, robot.radius + robot.max_tracking_error)

    def nb():
        K.neighbour_table(pos, robot.neighbor_dist, m, idx, d2, cnt)

    def te():
        eps_max = robot.max_tracking_error
        K.tracking_eps(pos, radii, idx, d2, cnt, eps_max, obst[0], obst[1], mp, mr, eps)

    def st():
        K.step(
            pos, vel, pref, line_radius, np.full(n, robot.linear_speed_limit), static,
            robot.time_horizon, robot.control_period, idx, cnt, *obst, 2.0, mp, mv, mr,
            robot.neighbor_dist, True, heading, eps, table.grid, table.vertices, table.edge_dir,
            table.edge_len, result, fb,
        )  # fmt: skip

    def uc():
        K.unicycle_controls(
            result, heading, robot.orientation_time, angular_limit(robot),
            robot.linear_speed_limit, robot.wheel_base, v, w,
        )  # fmt: skip

    def whole():
        real(seen["poses"], vel, pref, robot, dt=robot.control_period, static=static)

    sim = rvo_simulator(robot, n, robot.control_period)
    for k in range(n):
        sim.set_agent_position(k, (float(pos[k, 0]), float(pos[k, 1])))
        sim.set_agent_velocity(k, (float(vel[k, 0]), float(vel[k, 1])))
        sim.set_agent_pref_velocity(k, (float(pref[k, 0]), float(pref[k, 1])))

    def rvo():
        sim.do_step()  # moves the agents: the state drifts one tick a call

    stages = (
        ("neighbour_table", nb),
        ("tracking_eps", te),
        ("step", st),
        ("unicycle_controls", uc),
        ("nh_orca (whole)", whole),
        ("rvo2 do_step", rvo),
    )
    for name, f in stages:
        f()
        print(f"{name:20s} {best(f, args.repeat):7.2f} ms", flush=True)
    print(f"neighbours per robot: mean {cnt.mean():.1f}, max {cnt.max()} (max_neighbors {m}); "
          f"fallback (3-D program) {int(fb.sum())} robots")  # fmt: skip


if __name__ == "__main__":
    main()
