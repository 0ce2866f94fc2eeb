"""The lab backend (``swarmstage run --config FILE``): the stack's nodes on the lab PC.

Frames come from the camera node (a live camera, or a recording played at its own pace), the
radio writes SSR1 to the serial dongle, the planner ticks on the wall clock, each node on a
thread of its own with its own zenoh session (or, with ``processes``, the planner and the
tracker as ``swarmstage node`` processes). The run's first session listens on the bus config's
endpoint; every node connects there, and so does an operator (``swarmstage show stop``). The
measurement listener measures on the tracked poses, so a lab run has the same summary as a
simulated one. The safety path (operator stop, pose timeout, all-stop) is swarmstage.safety's;
the lab configuration is swarmstage.lab_config's (format: docs/lab.md).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from swarmstage.lab_config import PROCESS_NODES, LabConfig
from swarmstage.measure import RunResult
from swarmstage.progress import Progress
from swarmstage.runner import NodeThread, Run, RunStats
from swarmstage.safety import SafeRadio, ssr1_link
from swarmstage.stack import Stack

log = logging.getLogger(__name__)


class LabRun:
    """The lab stack. ``start()`` brings every node up (raises if one fails), ``wait(stop)``
    returns when ``stop`` is set, a node fails or the camera ends, ``shutdown()`` stops the
    robots and everything else, ``result()`` is what the run measured. :func:`run_lab` does
    all of it.

    The nodes' cores are reachable while it runs: ``threads[name].core`` for camera, tracker,
    planner, radio (a swarmstage.safety.SafeRadio), monitor, measure."""

    def __init__(
        self,
        config: LabConfig,
        *,
        record: str | None = None,
        serve: int | None = None,
        processes: tuple[str, ...] | None = None,
        endpoint: str | None = None,
    ) -> None:
        self.config = config
        self.stack = Stack.for_lab(config, endpoint=endpoint)
        self.run = Run(self.stack)
        self.processes = tuple(config.processes if processes is None else processes)
        self.record = record if record is not None else config.record
        self.serve = serve if serve is not None else config.serve
        self.keys = self.stack.keys
        self.endpoint = self.stack.endpoint
        self._wall0: float | None = None
        self._result: RunResult | None = None

    @property
    def threads(self) -> dict[str, NodeThread]:
        return self.run.threads

    @property
    def procs(self) -> dict[str, Any]:
        return self.run.procs

    @property
    def stats(self) -> RunStats:
        return self.run.stats

    @property
    def session(self) -> Any:
        return self.run.session

    def start(self, timeout: float | None = None) -> None:
        """Open the listening session and start every node; raises RuntimeError (after shutting
        down what started) when a node does not come up (within ``timeout`` s; default
        swarmstage.warm.start_timeout: longer while the kernels are not compiled yet)."""
        from swarmstage.warm import start_timeout

        if timeout is None:
            timeout = start_timeout()
        run = self.run
        run.open()
        self._wall0 = time.monotonic()
        try:
            # the radio first, the camera last: commands have a way out before any pose exists
            run.start("radio")
            for name in PROCESS_NODES:
                if name in self.processes:
                    run.spawn(name)
                else:
                    run.start(name)
            if self.record or self.serve:
                run.start("monitor", record=self.record, serve=self.serve)
            run.start("measure")
            run.wait_ready(timeout)
            cam = run.start("camera")
            if not cam.ready.wait(timeout) or cam.error is not None:
                raise RuntimeError(f"node camera did not start: {cam.error}")
        except BaseException:
            run.shutdown("start failed")
            raise
        radio = run.core("radio")
        link = ssr1_link(radio.gate.sink) if isinstance(radio, SafeRadio) else None
        if link is not None and link.ticks == 0:
            log.warning(
                "radio link %s not open yet (%s): retrying; the robots get nothing meanwhile",
                link.url, link.last_error or "opening",
            )  # fmt: skip
        log.info(
            "lab run up: %d robots, show %s, camera %s, radio %s, bus %s",
            len(self.config.fleet.robots), self.config.show.show.name,
            self.config.camera_source, self.config.radio.port, self.endpoint,
        )  # fmt: skip

    def wait(
        self, stop: threading.Event, poll: float = 0.05, progress: Progress | None = None
    ) -> str:
        """Until ``stop`` is set, a node fails or the camera stream ends; returns why."""
        steps = len(self.config.show.show.steps)
        while not stop.wait(poll):
            why = self.run.failure(ended_ok=("camera",))
            if why == "camera ended":
                return "camera stream ended"
            if why is not None:
                return why
            if progress is not None:
                m = self.run.core("measure")
                t = time.monotonic() - (self._wall0 or time.monotonic())
                progress.update(t, m.step, steps, m.names.get(m.step, ""))
        return "stop requested"

    def shutdown(self, reason: str = "shutdown") -> None:
        """Stop the robots first, then every node. Idempotent."""
        self.run.shutdown(reason)

    def result(self) -> RunResult:
        """What the run measured on the tracked poses (after :meth:`shutdown`)."""
        if self._result is not None:
            return self._result
        measure = self.run.threads["measure"].core
        measure.finish()
        wall = 0.0 if self._wall0 is None else time.monotonic() - self._wall0
        s = self.stats
        extra = {
            "loop": "lab",
            "processes": list(self.processes),
            "shutdown_reason": s.shutdown_reason,
            "all_stop_sent": s.all_stop_sent,
            "stale_ticks": s.stale_ticks,
            "operator_stops": s.operator_stops,
        }
        camera = self.run.threads.get("camera")
        if camera is not None and camera.core is not None:
            extra["camera"] = camera.core.stats()  # frames, dropped, reconnects, longest gap
        self._result = measure.result(wall_time=wall, extra=extra)
        return self._result


def run_lab(
    config: LabConfig,
    stop: threading.Event,
    *,
    record: str | None = None,
    serve: int | None = None,
    on_start: Callable[[LabRun], None] | None = None,
    progress: Progress | None = None,
) -> LabRun:
    """Run the lab stack until ``stop`` is set (or a node fails / the camera ends), then shut
    down with an all-stop. Returns the finished run (its ``stats``, its ``result()``)."""
    lab = LabRun(config, record=record, serve=serve)
    lab.start()
    try:
        if on_start is not None:
            on_start(lab)
        reason = lab.wait(stop, progress=progress)
    except BaseException:
        lab.shutdown("error")
        raise
    finally:
        if progress is not None:
            progress.close()
    lab.shutdown(reason)
    return lab
