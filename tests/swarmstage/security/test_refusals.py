"""Reading zenoh's own log into refusals (swarmstage.security.refusals), on lines zenoh 1.x
really printed in tests/swarmstage/security/test_attacks.py (zenoh_acl_log.txt beside this file:
a monitor and a tracker certificate declaring ``cmd``, the tracker's forged puts and its show
"stop" queries, two refused TLS handshakes)."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from swarmstage.security import refusals
from swarmstage.security.refusals import RefusalReader

LINES = (Path(__file__).with_name("zenoh_acl_log.txt")).read_text(encoding="utf-8").splitlines()
CMD = "swarmstage/arena0/cmd"
TRACKER = "d72e7d1f4fed2f47418c957ce85d6af0"


@pytest.fixture
def logged(caplog, monkeypatch):
    caplog.set_level(logging.DEBUG, logger="swarmstage.bus.refusals")

    def read(lines: list[str]) -> list[str]:
        caplog.clear()
        monkeypatch.setattr(refusals, "stats", refusals.RefusalStats())  # nothing seen yet
        reader = RefusalReader()
        for line in lines:
            reader.line(line)
        return [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]

    return read


def test_a_declaration_batch_is_not_an_attempt_and_what_follows_is_logged_once(logged):
    out = logged(LINES)
    acl = [m for m in out if not m.startswith("bus: refused a TLS")]
    # the monitor may subscribe to cmd: its declaration said "may not Put" 8 times, logged 0
    assert not any("refused monitor" in m for m in acl)
    # the tracker: 2 forged puts (from zenoh's cache, the id only: the CN from its batch), then
    # 2 show "stop" queries decided directly; each logged once
    assert acl == [
        f"bus: refused tracker (zenoh id {TRACKER}): Put on {CMD} (not in role tracker's row, "
        "docs/bus.md)",
        f"bus: refused tracker (zenoh id {TRACKER}): Query on swarmstage/arena0/show (not in "
        "role tracker's row, docs/bus.md)",
    ]
    assert refusals.stats.acl == {
        ("tracker", "Put", CMD): 2,
        ("tracker", "Query", "swarmstage/arena0/show"): 2,
    }


def test_another_peers_direct_refusal_inside_a_batch_is_logged(logged):
    # the viewer's direct Put on cmd arrives on another zenoh thread while the tracker's
    # declaration batch on cmd is being printed (the two attacks of test_attacks overlap on a
    # slow machine): it is an attempt, not part of the tracker's batch
    batch = next(i for i, line in enumerate(LINES) if TRACKER in line)
    put = next(x for x in LINES if TRACKER in x and "Put (ingress)" in x and "cached" not in x)
    viewer = put.replace(TRACKER, "7e8981ed2f9710d585dbe43664d2f00")
    viewer = viewer.replace("CertCommonName(tracker)", "CertCommonName(viewer)")
    viewer = viewer.replace("ThreadId(17)", "ThreadId(16)")
    assert "unauthorized to Put (ingress)" in viewer
    out = logged(LINES[: batch + 5] + [viewer] + LINES[batch + 5 :])
    viewer_puts = [m for m in out if m.startswith("bus: refused viewer (zenoh id 7e89")]
    assert len(viewer_puts) == 1 and f"Put on {CMD}" in viewer_puts[0]
    # the same line on the tracker's own thread but for another peer ends the batch too
    out = logged(LINES[: batch + 5] + [viewer.replace("ThreadId(16)", "ThreadId(17)")])
    assert any(m.startswith("bus: refused viewer") for m in out)


def test_refused_tls_handshakes_are_logged_once_per_reason_per_10_s(logged):
    tls = [line for line in LINES if "zenoh_link_tls" in line]
    out = logged(tls + tls)
    assert len(out) == 2  # two reasons (another CA's alert, an expired certificate), once each
    assert all(m.startswith("bus: refused a TLS connection (") for m in out)
    assert sum(refusals.stats.tls.values()) == 4
