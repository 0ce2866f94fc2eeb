"""Compile the numba kernels once, at set-up: ``python -m swarmstage.warm``.

The kernels (planner avoidance and assignment, tracker detection, simulated camera and world)
are compiled with ``cache=True``: the first process that calls one compiles it (20-30 s for
all of them on a 2-core machine) and writes it to the on-disk cache beside its module; every
later process loads it in well under a second. ``scripts/bootstrap.sh`` runs this module
after each install, so a fresh clone's first ``swarmstage sim`` does not sit silent while it
compiles. It runs a 4-robot full loop for a few simulated seconds (every kernel of the main
job: rendering, tracking, planning, the world) on a free loopback endpoint, after the ideal loop's.
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import time
from pathlib import Path

# one module of each package whose kernels the main job compiles: their cache index files
# (``__pycache__/<module>.<function>-<line>.py311.nbi``) say whether the cache is filled
_KERNEL_MODULES = ("planner/orca_kernel.py", "tracker/detect.py", "simrobots/render_kernels.py")


_said = False  # say_if_compiling has spoken in this process


def kernels_cached() -> bool:
    """True when numba's on-disk cache holds kernels of each package the main job uses (a
    process then loads them in under a second instead of compiling for half a minute)."""
    root = Path(__file__).resolve().parent.parent
    elsewhere = os.environ.get("NUMBA_CACHE_DIR")  # numba's own override of the cache folder
    for module in _KERNEL_MODULES:
        path = root / module
        if elsewhere:
            found = any(Path(elsewhere).rglob(f"{path.stem}.*.nbi"))
        else:
            found = any((path.parent / "__pycache__").glob(f"{path.stem}.*.nbi"))
        if not found:
            return False
    return True


def start_timeout(cached: float = 60.0, compiling: float = 600.0) -> float:
    """s a run waits for its nodes to start: a node compiles its kernels while it starts (the
    planner's avoidance, up to minutes on a loaded 2-core machine), so a run whose kernels
    are not cached yet waits longer rather than failing its first start."""
    return cached if kernels_cached() else compiling


def say_if_compiling(stream=None) -> None:
    """One line on stderr before a run whose kernels are not compiled yet (once a process)."""
    global _said
    if not _said and not kernels_cached():
        _said = True
        print(
            "swarmstage: compiling kernels (first run only, up to a minute)",
            file=sys.stderr if stream is None else stream,
            flush=True,
        )


def main() -> int:
    from swarmstage.bus import free_port, loopback_endpoint
    from swarmstage.cli import main as cli

    t0 = time.monotonic()
    # the ideal loop first: it compiles the planner's and the world's kernels in this thread,
    # with no node start-up timeout; the full loop then adds the camera's and the tracker's
    runs = (
        ["sim", "--robots", "4", "--duration", "3", "--quiet", "--loop", "ideal"],
        ["sim", "--robots", "4", "--duration", "3", "--quiet"]
        + ["--endpoint", loopback_endpoint(free_port())],
    )
    for argv in runs:
        with contextlib.redirect_stdout(io.StringIO()):
            code = cli(argv)
        if code not in (0, 1):  # 1: the short run ended before the show did
            print(f"swarmstage: kernel warm-up `{' '.join(argv)}` exited {code}", file=sys.stderr)
            return code
    print(f"swarmstage: kernels compiled in {time.monotonic() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
