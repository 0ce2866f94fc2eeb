"""A campaign on a Dask distributed cluster (``swarmstage campaign --scheduler tcp://HOST:PORT``):
``dask scheduler`` and ``dask worker`` processes on the lab's machines, swarmstage installed on
each (docs/testing.md "Campaigns").

Each episode is one task; the task runs the episode exactly as a local run does
(pool.run_isolated: a process of its own, a free loopback bus endpoint on that machine, a
timeout). The client writes the log as results come back, so an episode is logged once
however often it ran: a worker that dies mid-episode loses nothing, the scheduler gives its
tasks to another worker (up to ``distributed.scheduler.allowed-failures`` deaths per task,
3 by default; after that the episode is an ``error``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from swarmstage.campaign.episodes import blank_record
from swarmstage.campaign.pool import run_isolated


def run_remote(ep: dict[str, Any]) -> dict[str, Any]:
    """The task: episode ``ep`` in its own process on this worker's machine."""
    from distributed import get_worker

    try:
        via = get_worker().address
    except ValueError:  # not on a worker (called directly)
        via = "local"
    return run_isolated(ep, via=via)


def run_on_cluster(
    address: str,
    episodes: Iterable[dict[str, Any]],
    on_record: Callable[[dict[str, Any]], None],
    *,
    connect_timeout: float = 30.0,
) -> None:
    """Submit every episode to the scheduler at ``address`` (tcp://HOST:PORT) and call
    ``on_record(record)`` on this thread as each comes back. A task that failed on the
    cluster (a worker lost too often: ``KilledWorker``) is an ``error`` record naming it."""
    from distributed import Client, as_completed

    try:
        client = Client(address, timeout=f"{connect_timeout}s")
    except OSError as e:
        raise ValueError(f"cannot reach the Dask scheduler at {address}: {e}") from None
    with client:
        eps = {}
        futures = []
        for ep in episodes:
            key = f"swarmstage-episode-{ep['spec_digest']}-{ep['campaign_seed']}-{ep['k']}"
            key += f"-{ep['loop']}-{ep['camera']}"
            fut = client.submit(run_remote, ep, key=key, pure=False)
            eps[fut.key] = ep
            futures.append(fut)
        for fut in as_completed(futures, raise_errors=False):
            ep = eps[fut.key]
            if fut.status == "finished":
                record = fut.result()
            else:
                record = blank_record(ep)
                exc = fut.exception()
                record["reason"] = f"lost on the cluster: {type(exc).__name__}: {exc}"
            fut.release()
            on_record(record)
