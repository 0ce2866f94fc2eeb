"""Randomized ideal-loop campaign, run by `swarmstage campaign` with the built-in spec
`ideal-random` (docs/testing.md "Campaigns"): random starts, random two-step shows of every
shape kind, 4 to 30 robots, 2 % wheel noise. 50 episodes by default, 500 with
`pytest --campaign`; each in a process of its own, two at a time."""

from __future__ import annotations

import pytest

from swarmstage.cli import main
from tests.swarmstage.test_campaign import by_k


@pytest.mark.slow
def test_campaign(campaign, tmp_path):
    episodes = 500 if campaign else 50
    log = tmp_path / "ideal.jsonl"
    args = ["campaign", "ideal-random", "--episodes", str(episodes), "--jobs", "2", "--quiet"]
    main([*args, "--log", str(log)])
    records = by_k(log)
    assert sorted(records) == list(range(episodes))
    bad = [(r["k"], r["n"], r["verdict"], r["reason"]) for r in records.values()]
    bad = [b for b in bad if b[2] != "ok"]
    assert not bad, bad
    assert all(r["contacts"] == 0 and len(r["ratios"]) == 2 for r in records.values())
