import math

import numpy as np
import pytest

from simrobots.world import World, WorldConfig, random_free_poses, wrap_angle


def test_straight_and_arc_kinematics(epuck):
    world = World(
        epuck, [[0.0, 0.0, 0.0], [1.0, 1.0, math.pi / 2]], WorldConfig(quantize_steps=False)
    )
    world.set_command(np.array([0.1, 0.1]), np.array([0.0, 1.0]))
    world.advance(1.0)
    # robot 0: 0.1 m straight along +x
    np.testing.assert_allclose(world.poses[0], [0.1, 0.0, 0.0], atol=1e-12)
    # robot 1: arc of radius 0.1 m turning left by 1 rad, starting at heading +y
    r = 0.1
    expected = [1.0 - r * (1 - math.cos(1.0)), 1.0 + r * math.sin(1.0), math.pi / 2 + 1.0]
    np.testing.assert_allclose(world.poses[1], expected, atol=1e-12)
    assert world.time == pytest.approx(1.0)
    np.testing.assert_allclose(world.odometer, [0.1, 0.1], atol=1e-12)


def test_wheel_limit_breach_is_counted_and_clamped(epuck):
    world = World(epuck, np.zeros((1, 3)), WorldConfig(quantize_steps=False))
    world.set_command(np.array([0.2]), np.array([0.0]))  # both wheels above 0.1288 m/s
    assert world.referee.wheel_limit_breaches == 2
    np.testing.assert_allclose(world.wheels, [[epuck.max_wheel_speed] * 2])
    world.set_command(np.array([0.12]), np.array([0.0]))
    assert world.referee.wheel_limit_breaches == 2
    # steps quantisation: 1000 steps/s is exactly the limit, not a breach
    q = World(epuck, np.zeros((1, 3)))
    q.set_wheel_steps(np.array([1000]), np.array([-1000]))
    assert q.referee.wheel_limit_breaches == 0
    q.set_wheel_steps(np.array([1001]), np.array([0]))
    assert q.referee.wheel_limit_breaches == 1


def test_contacts_counted_once_per_event(epuck):
    # two robots driving into each other head on, 0.2 m apart, 0.1 m/s each
    world = World(epuck, [[-0.1, 0.0, 0.0], [0.1, 0.0, math.pi]], WorldConfig(quantize_steps=False))
    world.set_command(np.array([0.1, 0.1]), np.zeros(2))
    world.advance(0.5)  # centres 0.1 m apart: touching since 0.09 m gap closed at 0.55 s? not yet
    assert world.referee.contacts == 0
    assert world.referee.min_separation == pytest.approx(0.1 - 0.09, abs=1e-9)
    world.advance(0.5)  # now overlapping
    assert world.referee.contacts == 1
    assert world.referee.contact_substeps > 0
    assert world.referee.min_center_distance < 0.09


def test_failed_robot_never_moves(epuck):
    world = World(epuck, [[0.0, 0.0, 0.0]])
    world.fail([0])
    world.set_command(np.array([0.1]), np.array([1.0]))
    world.advance(1.0)
    np.testing.assert_array_equal(world.poses[0], [0.0, 0.0, 0.0])


def test_noise_statistics(epuck):
    n = 2000
    world = World(
        epuck,
        np.column_stack([np.arange(n) * 0.2, np.zeros(n), np.zeros(n)]),
        WorldConfig(wheel_noise_rel=0.05, quantize_steps=False),
        seed=3,
    )
    world.set_command(np.full(n, 0.1), np.zeros(n))
    world.advance(1.0)
    travelled = world.poses[:, 0] - np.arange(n) * 0.2
    assert travelled.mean() == pytest.approx(0.1, rel=0.01)
    # mean of two wheels with 5 % each: 0.1 * 0.05 / sqrt(2) in distance
    assert travelled.std() == pytest.approx(0.1 * 0.05 / math.sqrt(2), rel=0.15)


def test_random_free_poses_clearance():
    rng = np.random.default_rng(0)
    poses = random_free_poses(50, np.array([0.75, 0.75]), 0.12, rng, margin=0.09)
    d = np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=2)
    assert d[np.triu_indices(50, 1)].min() >= 0.12
    assert np.all(np.abs(poses[:, :2]) <= 0.75 - 0.09)
    with pytest.raises(ValueError, match="cannot place 500 robots"):
        random_free_poses(500, np.array([0.5, 0.5]), 0.12, rng, max_tries=5)


def _free_poses_by_loop(n, half_extent, clearance, rng, *, occupied=None, margin=0.0):
    """The sampler as first written (one candidate at a time in Python): the draws the
    campaigns' episodes were defined with, which the kernel must reproduce exactly."""
    lo, hi = -half_extent + margin, half_extent - margin
    placed = np.empty((0, 2)) if occupied is None else np.asarray(occupied, np.float64)
    fixed = placed.shape[0]
    for _ in range(200):
        need = n - (placed.shape[0] - fixed)
        if need <= 0:
            break
        for c in rng.uniform(lo, hi, size=(4 * need + 8, 2)):
            if placed.shape[0] - fixed >= n:
                break
            if placed.shape[0] == 0 or np.min(np.linalg.norm(placed - c, axis=1)) >= clearance:
                placed = np.vstack([placed, c])
    return np.column_stack([placed[fixed:], rng.uniform(-np.pi, np.pi, size=n)])


def test_random_free_poses_draws_what_the_loop_drew():
    """Same seed, same poses as the one-at-a-time loop, with and without occupied places
    (a NaN place rejects every candidate near nothing, as np.min's NaN did)."""
    half = np.array([0.75, 0.75])
    for seed in range(12):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(1, 40))
        clearance = float(rng.choice([0.1, 0.12, 0.15]))
        occupied = rng.uniform(-0.7, 0.7, (int(rng.integers(0, 15)), 2)) if seed % 2 else None
        got = random_free_poses(
            n, half, clearance, np.random.default_rng(seed + 100), occupied=occupied, margin=0.09
        )
        want = _free_poses_by_loop(
            n, half, clearance, np.random.default_rng(seed + 100), occupied=occupied, margin=0.09
        )
        np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match="cannot place 3 robots"):
        random_free_poses(3, half, 0.1, np.random.default_rng(0), occupied=np.full((1, 2), np.nan))


def test_wrap_angle():
    np.testing.assert_allclose(
        wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi, 0.1])), [np.pi, np.pi, np.pi, 0.1]
    )


def _stepwise_reference(epuck, poses, wheels, duration, substep, touching):
    """Sub-step by sub-step arcs and an all-pairs contact count: what World.advance must equal."""
    poses = np.array(poses, np.float64)
    n = poses.shape[0]
    v = 0.5 * (wheels[:, 0] + wheels[:, 1])
    w = (wheels[:, 1] - wheels[:, 0]) / epuck.wheel_base
    steps = int(round(duration / substep))
    dt = duration / steps
    radius = 0.5 * epuck.diameter
    iu, ju = np.triu_indices(n, 1)
    contacts = substeps = 0
    low = np.inf
    for _ in range(steps):
        half = 0.5 * w * dt
        chord = v * dt * np.sinc(half / np.pi)
        poses[:, 0] += chord * np.cos(poses[:, 2] + half)
        poses[:, 1] += chord * np.sin(poses[:, 2] + half)
        poses[:, 2] = wrap_angle(poses[:, 2] + 2.0 * half)
        d = np.hypot(*(poses[iu, :2] - poses[ju, :2]).T)
        low = min(low, float(d.min()) - 2.0 * radius)
        hit = d < 2 * radius
        now = {(int(a), int(b)) for a, b in zip(iu[hit], ju[hit], strict=True)}
        if now:
            substeps += 1
            contacts += len(now - touching)
        touching = now
    return poses, contacts, substeps, low, touching


@pytest.mark.parametrize("spacing", [0.1, 0.3])  # a crowd that collides, a sparse swarm
def test_advance_matches_stepwise_arcs_and_all_pairs_referee(epuck, spacing):
    # advance() integrates all sub-steps at once and referees them from one pair list
    rng = np.random.default_rng(5)
    g = 12
    xy = np.stack(np.meshgrid(np.arange(g), np.arange(g)), -1).reshape(-1, 2) * spacing
    poses = np.column_stack([xy + rng.normal(0.0, 0.002, xy.shape), rng.uniform(-3, 3, g * g)])
    world = World(epuck, poses, WorldConfig(quantize_steps=False))
    ref_poses = poses.copy()
    contacts = substeps = 0
    low = world.referee.min_separation
    touching: set[tuple[int, int]] = set(world.referee.touching)
    for _ in range(15):
        wheels = rng.uniform(-epuck.max_wheel_speed, epuck.max_wheel_speed, (g * g, 2))
        world.set_wheel_speeds(wheels[:, 0], wheels[:, 1])
        ref_poses, c, s, m, touching = _stepwise_reference(
            epuck, ref_poses, wheels, 0.1, 0.01, touching
        )
        contacts, substeps, low = contacts + c, substeps + s, min(low, m)
        world.advance(0.1)
        d = world.poses - ref_poses
        assert np.abs(d[:, :2]).max() < 1e-12
        assert np.abs(wrap_angle(d[:, 2])).max() < 1e-12
        assert world.referee.touching == touching
    assert world.referee.contacts == contacts
    assert world.referee.contact_substeps == substeps
    assert world.referee.min_separation == pytest.approx(low, abs=1e-12)
    assert (contacts > 0) == (spacing < 0.2)
    assert world.time == pytest.approx(1.5)
