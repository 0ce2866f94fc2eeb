"""The campaign log: one JSON line per episode (docs/testing.md "Campaigns"), appended as each
episode ends, so a campaign stopped anywhere can be resumed (``--resume``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from swarmstage.config import ConfigError

# the keys every line has (docs/testing.md "Campaigns"); lines carry more (family, times, ...)
KEYS = (
    "k",
    "seed",
    "show",
    "n",
    "events",
    "verdict",
    "reason",
    "contacts",
    "min_separation",
    "ratios",
    "goals_dropped",
    "wall_s",
    "worker",
)


def read_log(path: str | Path) -> tuple[list[dict[str, Any]], int]:
    """The records of a log (in file order) and the number of lines that were not whole
    records (a line cut short when a campaign was killed mid-write)."""
    records, broken = [], 0
    p = Path(path)
    if not p.exists():
        return [], 0
    with p.open() as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                broken += 1
                continue
            if not isinstance(rec, dict) or "k" not in rec:
                broken += 1
                continue
            records.append(rec)
    return records, broken


def check_same_campaign(
    records: list[dict[str, Any]], path: str | Path, digest: str, seed: int
) -> None:
    """ConfigError unless every record is of the campaign (spec digest, seed)."""
    for rec in records:
        if rec.get("spec_digest") != digest or rec.get("campaign_seed") != seed:
            raise ConfigError(
                f"{path}: episode {rec.get('k')} is of another campaign (spec "
                f"{rec.get('spec')!r} digest {rec.get('spec_digest')}, seed "
                f"{rec.get('campaign_seed')}; this one: digest {digest}, seed {seed}): "
                "give another --log"
            )


class LogWriter:
    """Appends records to the log, one line each, flushed at once."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.parent and not self.path.parent.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)
        cut = False  # a line cut short by a kill: the next record starts a line of its own
        if self.path.exists() and self.path.stat().st_size:
            with self.path.open("rb") as f:
                f.seek(-1, 2)
                cut = f.read(1) != b"\n"
        self._f = self.path.open("a")
        if cut:
            self._f.write("\n")

    def write(self, record: dict[str, Any]) -> None:
        self._f.write(json.dumps(record, default=float) + "\n")
        self._f.flush()

    def close(self) -> None:
        self._f.close()
