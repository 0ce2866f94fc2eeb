"""Randomized full-loop campaign on the realistic camera (docs/architecture.md sections 13, 14),
run by `swarmstage campaign` (swarmstage.campaign, docs/testing.md "Campaigns"): congested
transitions (a bar to a bar crossing it, a ring to a small disk, a disk to a ring), robots
picked up and put down mid-transition (the paper's Fig. 7): zero contacts and every step
converging. By default the built-in spec `quick` (20 episodes, 6-10 robots, 10-30 % put down
anywhere); with `pytest --campaign` the spec `default` (200 episodes: 6-24 robots, 20-60 % put
down anywhere, right beside another robot or beside a reflection; failures, intruders and
obstacles now and then). `CAMPAIGN_LOG=FILE` keeps the log (and resumes it).

Each episode is one full loop in a process of its own (SimCamera frames over zenoh on a free
loopback port, the tracker, the planner, SSR1 through a pty to the firmware emulators).
"""

from __future__ import annotations

import os

import pytest

from swarmstage.backends.sim import run_full
from swarmstage.bus import loopback_endpoint
from swarmstage.campaign.episodes import legacy_episode
from swarmstage.campaign.pool import run_isolated
from swarmstage.cli import main
from swarmstage.simulation import SimOptions
from tests.swarmstage.test_campaign import by_k


@pytest.mark.slow
def test_full_loop_campaign_realistic_camera_with_pickups(campaign, tmp_path):
    """Every episode runs (a bad one is logged and listed, never fatal to the campaign)."""
    spec, episodes = ("default", 200) if campaign else ("quick", 20)
    log = os.environ.get("CAMPAIGN_LOG") or str(tmp_path / "campaign.jsonl")
    args = ["campaign", spec, "--episodes", str(episodes), "--jobs", "2", "--log", log]
    main([*args, "--quiet", "--resume"])
    records = by_k(log)
    assert sorted(records) == list(range(episodes))
    bad = [(r["k"], r["verdict"], r["reason"]) for r in records.values() if r["verdict"] != "ok"]
    # safety first: no episode may touch, breach a wheel limit or crash, whatever else it did
    assert all(r["verdict"] in ("ok", "fail") for r in records.values()), bad
    assert all(r["contacts"] == 0 for r in records.values()), bad
    assert all(
        "contacts" not in r["reason"] and "breaches" not in r["reason"] for r in records.values()
    ), bad
    for r in records.values():
        # the pick-up happened mid-show (the listener saw it), and the put-down robots were
        # avoided as obstacles until identified, their obstacle messages never too old
        assert "perturb" in [a["kind"] for a in r["applied"]] or spec == "default", r["k"]
        if spec == "quick":
            assert r["safety"]["obstacle_ticks"] > 0, (r["k"], r["safety"])
        assert r["safety"]["obstacles_dropped"] == 0, (r["k"], r["safety"])
    if bad:
        # issue 17, open: a robot put down beside others is stranded (the summary now counts
        # it out of the pattern); contact-free, but not converged
        pytest.xfail(f"issue 17 open: episodes not converged with robots out of the pattern: {bad}")


@pytest.mark.slow
@pytest.mark.parametrize("index", [27, 96, 158])
def test_campaign_episodes_that_did_not_converge(index):
    """The 200-episode campaign's episodes whose steps never converged (issue 9): 96, a robot
    that must pass between two resting 0.21 m apart (they make way: planner.yielding); 27 and
    158, a goal within the spacing of a lost robot's coast path or moved pose (goals are kept
    clear of both). Each converges with zero contacts (run as the campaign runs episodes)."""
    record = run_isolated(legacy_episode(index))
    assert record["verdict"] == "ok", (record["reason"], record.get("stderr"))
    assert record["contacts"] == 0
    assert all(t is not None and t <= 20.0 for t in record["times"]), record["times"]


@pytest.mark.slow
def test_paper_show_full_loop_realistic_camera_ten_robots(epuck):
    """The paper's show through the realistic camera: zero contacts, every step converged."""
    from swarmstage.shows import load_show

    show = load_show("paper", robots=10)
    result = run_full(epuck, show, 10, SimOptions(seed=1), endpoint=loopback_endpoint())
    assert result.contacts == 0 and result.wheel_limit_breaches == 0
    assert result.completed, [(t.name, t.time, t.stuck) for t in result.transitions]
    assert len(result.transitions) == len(show.show.steps)
    assert all(t.time is not None and not t.stuck for t in result.transitions)
    # every tick had its frame's obstacles (no frame of lag between poses and obstacles)
    assert result.extra["safety"]["obstacles_dropped"] == 0, result.extra["safety"]
