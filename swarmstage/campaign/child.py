"""The entry of an episode's own process (``python -m swarmstage.campaign.child``, started by
swarmstage.campaign.pool.run_isolated): first of all it ties its life to its parent's, then it
runs swarmstage.campaign.episodes.main. Nothing heavy is imported before that, so a campaign
or a Dask worker killed while the process starts leaves no orphan."""

from __future__ import annotations

import os
import sys

PARENT_ENV = "SWARMSTAGE_EPISODE_PARENT"  # the pid of the process that started this one


def die_with_parent() -> None:
    """Linux: SIGKILL when the thread that started this process ends (PR_SET_PDEATHSIG); and
    exit at once if the parent is already gone (it died before the call)."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        try:
            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
        except OSError:
            pass
    parent = os.environ.get(PARENT_ENV)
    if parent and os.getppid() != int(parent):
        os._exit(3)


if __name__ == "__main__":
    die_with_parent()
    from swarmstage.campaign.episodes import main

    sys.exit(main())
