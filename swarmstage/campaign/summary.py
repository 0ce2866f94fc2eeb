"""What a campaign prints: verdict counts per family, the totals, the worst episodes with the
command that reruns each, and the progress line while it runs."""

from __future__ import annotations

import shlex
import time
from collections import Counter
from typing import Any, TextIO

from swarmstage.campaign.episodes import VERDICTS
from swarmstage.progress import ProgressLine

WORST = 5  # episodes listed
SEVERITY = {"error": 0, "fail": 1, "ok": 2, "refused": 3}


def worst(records: list[dict[str, Any]], count: int = WORST) -> list[dict[str, Any]]:
    """The worst episodes: errors, then failures, then the others by minimum separation
    (smallest first); refused episodes last."""

    def key(r):
        sep = r.get("min_separation")
        return (SEVERITY.get(r["verdict"], 0), float("inf") if sep is None else sep, r["k"])

    return sorted(records, key=key)[:count]


def rerun_command(
    spec_arg: str, seed: int, k: int, *, loop: str | None = None, camera: str | None = None
) -> str:
    """The command that reruns episode k alone (its line goes to rerun-K.jsonl)."""
    parts = ["swarmstage", "campaign", spec_arg, "--seed", str(seed), "--only", str(k)]
    if loop:
        parts += ["--loop", loop]
    if camera:
        parts += ["--camera", camera]
    parts += ["--log", f"rerun-{k}.jsonl"]
    return shlex.join(parts)


def counts(records: list[dict[str, Any]]) -> dict[str, dict[str, int]]:
    """{family: {verdict: count}} and the totals under "all"."""
    out: dict[str, Counter] = {}
    for r in records:
        out.setdefault(r.get("family", r.get("show", "?")), Counter())[r["verdict"]] += 1
    total = Counter()
    for c in out.values():
        total.update(c)
    result = {fam: {v: c.get(v, 0) for v in VERDICTS} for fam, c in sorted(out.items())}
    result["all"] = {v: total.get(v, 0) for v in VERDICTS}
    return result


def totals(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Figures over the episodes that ran (ok and fail): contacts, the worst minimum
    separation (m), the worst transition ratio, wall seconds per episode."""
    ran = [r for r in records if r["verdict"] in ("ok", "fail")]
    seps = [r["min_separation"] for r in ran if r.get("min_separation") is not None]
    ratios = [x for r in ran for x in r.get("ratios") or [] if x is not None]
    walls = [r["wall_s"] for r in records if r.get("wall_s") is not None]
    return {
        "episodes": len(records),
        "ran": len(ran),
        "contacts": sum(r.get("contacts") or 0 for r in ran),
        "episodes_with_contacts": sum(1 for r in ran if r.get("contacts")),
        "stuck": sum(1 for r in ran if "stuck" in (r.get("reason") or "")),
        "min_separation": min(seps) if seps else None,
        "worst_ratio": max(ratios) if ratios else None,
        "wall_s_mean": sum(walls) / len(walls) if walls else None,
        "wall_s_total": sum(walls),
    }


def print_summary(
    records: list[dict[str, Any]],
    out: TextIO,
    *,
    spec_arg: str,
    seed: int,
    loop: str | None = None,
    camera: str | None = None,
) -> None:
    """The table of verdicts per family, the totals and the worst episodes."""
    table = counts(records)
    width = max([len(f) for f in table] + [8])
    print(f"{'family':<{width}}" + "".join(f"{v:>9}" for v in VERDICTS), file=out)
    for fam, c in table.items():
        if fam == "all":
            continue
        print(f"{fam:<{width}}" + "".join(f"{c[v]:>9}" for v in VERDICTS), file=out)
    c = table["all"]
    print(f"{'all':<{width}}" + "".join(f"{c[v]:>9}" for v in VERDICTS), file=out)
    t = totals(records)
    sep = "-" if t["min_separation"] is None else f"{1000 * t['min_separation']:.1f} mm"
    ratio = "-" if t["worst_ratio"] is None else f"{t['worst_ratio']:.2f}"
    wall = "-" if t["wall_s_mean"] is None else f"{t['wall_s_mean']:.1f} s"
    print(
        f"{t['episodes']} episodes: contacts {t['contacts']} (in {t['episodes_with_contacts']} "
        f"episodes), stuck {t['stuck']}, worst min separation {sep}, worst transition ratio "
        f"{ratio}, wall per episode {wall}",
        file=out,
    )
    bad = [r for r in worst(records) if r["verdict"] in ("error", "fail")]
    listed = bad or worst(records, 3)
    if listed:
        print("worst episodes:" if bad else "closest episodes:", file=out)
    for r in listed:
        sep = r.get("min_separation")
        sep_s = "-" if sep is None else f"{1000 * sep:.1f} mm"
        why = f": {r['reason']}" if r.get("reason") else ""
        print(
            f"  {r['k']}: {r['verdict']} {r.get('family', '')} n={r['n']} min sep {sep_s}{why}",
            file=out,
        )
        print(f"    {rerun_command(spec_arg, seed, r['k'], loop=loop, camera=camera)}", file=out)


class CampaignProgress(ProgressLine):
    """The campaign's progress line on stderr, only on a terminal, rewritten in place
    (swarmstage.progress.ProgressLine: at most once per ``period`` wall s); ``close`` writes
    the final state, then ends the line.

        campaign: 37/200 episodes  2 failed  3.1 episodes/min
    """

    def __init__(
        self,
        total: int,
        *,
        stream: TextIO | None = None,
        enabled: bool | None = None,
        period: float = 0.5,
    ) -> None:
        super().__init__(stream=stream, enabled=enabled, period=period)
        self.total = total
        self.done = 0
        self.failed = 0  # fail and error
        self._pending = self.line  # a campaign with nothing to run still says so on close

    def line(self) -> str:
        wall = time.monotonic() - self._wall0
        rate = 60.0 * self.done / wall if wall > 0 else 0.0
        return (
            f"campaign: {self.done}/{self.total} episodes  {self.failed} failed  "
            f"{rate:.1f} episodes/min"
        )

    def episode(self, verdict: str) -> None:
        """An episode ended with ``verdict``."""
        self.done += 1
        if verdict in ("fail", "error"):
            self.failed += 1
        self.offer(self.line)
