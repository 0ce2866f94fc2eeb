"""The tracker's time per realistic frame (swarmstage.bench.tracker.frame_time: 10 and 50
robots), this checkout's tracker against another commit's (``--base=DIR``: a copy of its
tracker/, e.g. ``mkdir DIR && git archive e05d11e tracker | tar -x -C DIR``), run alternately in
subprocesses so that both see the same load. Prints the medians and their ratio.

    .venv/bin/python scripts/still_cpu.py --base=/tmp/base [--rounds 2] [--frames 60]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = """
import json, sys
sys.path.insert(0, {root!r})
if {base!r}:
    sys.path.insert(0, {base!r})
import tracker
from swarmstage.bench.tracker import frame_time
out = {{n: frame_time(n, 20, {frames})["median_ms"] for n in (10, 50)}}
print(json.dumps({{"tracker": tracker.__file__, "ms": out}}))
"""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--base", required=True)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--frames", type=int, default=60)
    args = p.parse_args()
    got: dict[str, list[dict]] = {"base": [], "this": []}
    for _ in range(args.rounds):
        for name, base in (("base", args.base), ("this", "")):
            code = CHILD.format(root=str(ROOT), base=base, frames=args.frames)
            res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
            line = json.loads(res.stdout.strip().splitlines()[-1])
            got[name].append(line["ms"])
            print(name, line, flush=True)
    for n in ("10", "50"):
        b = min(r[n] for r in got["base"])
        t = min(r[n] for r in got["this"])
        print(
            f"{n} robots: base {b:.2f} ms, this {t:.2f} ms per frame (best of rounds), "
            f"ratio {t / b:.2f}"
        )


if __name__ == "__main__":
    main()
