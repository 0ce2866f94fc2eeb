"""`swarmstage bench`: the performance report.

Each module in this package named in SECTIONS defines ``run(quick: bool) -> dict``, returning
JSON-serialisable figures (medians in milliseconds, ratios, counts). ``quick`` shrinks the
repetitions so tests can check the report's shape in seconds.
"""

from __future__ import annotations

import importlib
import platform
import time
from typing import Any

SECTIONS = ("planner", "avoidance", "tracker", "radio", "bus", "ideal", "fullloop", "camera")


def run_all(sections: tuple[str, ...] = SECTIONS, *, quick: bool = False) -> dict[str, Any]:
    report: dict[str, Any] = {
        "machine": {"python": platform.python_version(), "processor": platform.machine()},
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "quick": quick,
    }
    for name in sections:
        try:
            module = importlib.import_module(f"swarmstage.bench.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"swarmstage.bench.{name}":
                continue  # section not built yet
            raise
        report[name] = module.run(quick)
    return report
