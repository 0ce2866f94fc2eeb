"""Compare the campaign spec's event tables ([fail], [intruder], [obstacle]) as parsed by
swarmstage/campaign/spec.py at a git revision and in the working tree: the built-in specs'
digests and values, and the result (value or error message) of a set of good and bad tables.
A check that a refactoring of the parsers changed nothing.

Run from the repository root: ``python scripts/compare_spec_events.py [REV]`` (REV default
HEAD); prints the differences and exits 1 if there are any.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import tempfile
from pathlib import Path

from swarmstage.campaign import spec as new
from swarmstage.config import ConfigError, Where

rev = sys.argv[1] if len(sys.argv) > 1 else "HEAD"
text = subprocess.run(
    ["git", "show", f"{rev}:swarmstage/campaign/spec.py"], capture_output=True, text=True
).stdout
with tempfile.TemporaryDirectory() as tmp:
    path = Path(tmp) / "old_spec.py"
    path.write_text(text)
    loader = importlib.util.spec_from_file_location("old_spec", path)
    old = importlib.util.module_from_spec(loader)
    sys.modules["old_spec"] = old
    loader.loader.exec_module(old)

TABLES = [
    {},
    {"probability": 0.3},
    {"probability": 1.5},
    {"probability": -1},
    {"robots": 3},
    {"robots": [2, 1]},
    {"robots": [0, 1]},
    {"after": [1, 2], "probability": 0.1},
    {"after": -1, "robots": "x"},
    {"radius": [0.01, 0.02], "speed": 0.1, "start": [1, 1]},
    {"radius": 0, "speed": -1},
    {"count": [1, 5], "size": 0.1},
    {"count": 0, "size": [0.2, 0.1], "probability": 2},
    {"bogus": 1},
    {"probability": True},
    [],
]


def outcome(fn, data):
    try:
        return repr(fn(data, Where("x.toml", "t")))
    except ConfigError as e:
        return f"error: {e}"


diffs = 0
for name in ("_fail", "_intruder", "_obstacle"):
    for data in TABLES:
        a, b = outcome(getattr(old, name), data), outcome(getattr(new, name), data)
        if a.replace("old_spec", "swarmstage.campaign.spec") != b:
            diffs += 1
            print(f"{name}({data!r}):\n  old {a}\n  new {b}")
for spec_name in new.builtin_specs():
    a, b = old.load_spec(spec_name), new.load_spec(spec_name)
    if a.digest != b.digest or a.as_dict() != b.as_dict():
        diffs += 1
        print(f"{spec_name}: digest {a.digest} -> {b.digest}")
print(f"{diffs} differences")
sys.exit(1 if diffs else 0)
