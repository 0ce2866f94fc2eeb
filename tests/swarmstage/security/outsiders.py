"""What the security tests' module fixtures (test_attacks.py, test_lies.py) share: a log
handler keeping the lines, the reports of the outsider processes they start (attacker.py,
liar.py) and the operator's show requests."""

from __future__ import annotations

import json
import logging
import subprocess

from swarmstage.messages import ShowReply, ShowRequest
from swarmstage.node import request


class Collect(logging.Handler):
    """Keeps the messages of the INFO and higher records it is handed, in ``lines``."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


def reports(procs: dict[str, subprocess.Popen], skip: tuple[str, ...] = ()) -> dict[str, dict]:
    """Waits for every process (60 s, then kills it) and returns the report of each, by name:
    the last line it printed, JSON; one that printed nothing has none, ``skip`` are processes
    whose output is no report."""
    out_by_name = {}
    for name, p in procs.items():
        try:
            out, _ = p.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            p.kill()
            out, _ = p.communicate()
        if name not in skip and out and out.strip():
            out_by_name[name] = json.loads(out.strip().splitlines()[-1])
    return out_by_name


def ask_show(operator: dict, session, key: str, verb: str, t: float) -> None:
    """The operator's show request ``verb`` ("stop", "next") on ``session`` to the show key
    ``key``: the reply in ``operator[verb]``, the simulated time it was asked at (s) in
    ``operator[verb + "_t"]``."""
    operator[verb] = request(session, key, ShowRequest(verb), ShowReply)
    operator[f"{verb}_t"] = t
