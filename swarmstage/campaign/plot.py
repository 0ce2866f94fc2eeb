"""``--plot``: the campaign's distributions (minimum separation, transition ratio, wall time per
episode), one histogram each, ok and failed episodes stacked."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def plot_campaign(records: list[dict[str, Any]], path: str | Path, title: str = "") -> None:
    """Write the three histograms to ``path`` (.png, .pdf, .svg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = {
        "ok": [r for r in records if r["verdict"] == "ok"],
        "fail / error": [r for r in records if r["verdict"] in ("fail", "error")],
    }
    colors = {"ok": "tab:blue", "fail / error": "tab:red"}
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    panels = (
        (
            "minimum separation (mm)",
            lambda r: [] if r.get("min_separation") is None else [1000 * r["min_separation"]],
        ),
        ("transition ratio (time / bound)", lambda r: [x for x in r.get("ratios") or [] if x]),
        ("wall time per episode (s)", lambda r: [] if r.get("wall_s") is None else [r["wall_s"]]),
    )
    for ax, (label, values) in zip(axes, panels, strict=True):
        data = [[v for r in rs for v in values(r)] for rs in groups.values()]
        if any(data):
            ax.hist(data, bins=30, stacked=True, color=list(colors.values()), label=list(groups))
        ax.set_xlabel(label)
        ax.set_ylabel("count")
    axes[0].legend()
    counts = {k: len(v) for k, v in groups.items()}
    head = f"{title}: " if title else ""
    fig.suptitle(f"{head}{len(records)} episodes, {counts['ok']} ok, "
                 f"{counts['fail / error']} fail or error")  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
