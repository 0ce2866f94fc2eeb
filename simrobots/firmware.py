"""SSR1 robot firmware emulator: what the modified e-pucks run, minus the motors.

Every robot hears the whole radio broadcast. ``RobotFirmware`` acts on a record only when it
came in a frame with a valid CRC (the stream parser drops everything else), is addressed to it,
and carries a newer sequence number than the last frame it acted on ((seq - last) mod 256 in
1..127). Its watchdog sets both wheels to 0 when no valid frame for it arrived for ``watchdog``
seconds (0.5 s); once the watchdog has fired any sequence number is accepted again, so a
restarted PC (seq back at 0) takes over without waiting.

``FirmwareBank`` is a fleet of them behind one ``FrameParser`` (each real robot runs its own,
identical parser on the same bytes). ``StreamHost`` runs a bank on a live byte source in a
thread: the master side of a pty, a socket, or any readable file descriptor; the source can be
detached and re-attached (a device unplugged and plugged back) while the watchdog keeps running.
"""

from __future__ import annotations

import errno
import logging
import math
import os
import select
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from radio.ssr1 import FrameParser, Record, is_newer

log = logging.getLogger(__name__)

WATCHDOG = 0.5  # s


@dataclass(frozen=True, eq=False)
class Applied:
    """One command a robot acted on: arrival time (monotonic s), seq, wheel steps/s, LEDs."""

    time: float
    seq: int
    left: int
    right: int
    leds: np.ndarray  # (3, 3, 3) uint8


class RobotFirmware:
    """One robot's command handling: wheels (steps/s), LED matrix, sequence check, watchdog."""

    def __init__(
        self,
        address: int,
        *,
        watchdog: float = WATCHDOG,
        max_wheel_steps: int = 1000,
        record: bool = False,
    ) -> None:
        self.address = address
        self.watchdog = watchdog
        self.max_wheel_steps = max_wheel_steps
        self.left = 0
        self.right = 0
        self.leds = np.zeros((3, 3, 3), np.uint8)
        self.last_seq: int | None = None
        self.last_valid: float | None = None  # monotonic time of the last accepted frame
        self.stopped_at: float | None = None  # when the watchdog last fired
        self.accepted = 0
        self.old_seq = 0
        self.watchdog_trips = 0
        self.history: list[Applied] | None = [] if record else None

    @property
    def moving(self) -> bool:
        return self.left != 0 or self.right != 0

    def apply(self, seq: int, record: Record, now: float) -> bool:
        """Act on a record addressed to this robot; False when its seq is not newer."""
        if (
            self.last_seq is not None
            and self.stopped_at is None
            and not is_newer(seq, self.last_seq)
        ):
            self.old_seq += 1
            return False
        self.last_seq = seq
        self.last_valid = now
        self.stopped_at = None
        self.accepted += 1
        if record.stop:
            self.left = self.right = 0
        else:
            # The motor driver enforces its own limit too, whatever arrived.
            lim = self.max_wheel_steps
            self.left = max(-lim, min(lim, record.left))
            self.right = max(-lim, min(lim, record.right))
        if record.leds_valid:
            self.leds = record.leds.copy()
        if self.history is not None:
            self.history.append(Applied(now, seq, self.left, self.right, self.leds))
        return True

    def check_watchdog(self, now: float) -> bool:
        """Stop the wheels if nothing valid arrived for ``watchdog`` s; True when it fired now."""
        if self.stopped_at is not None:
            return False
        since = self.last_valid
        if since is None or now - since >= self.watchdog:
            if since is not None or self.moving:
                self.watchdog_trips += 1
            self.left = self.right = 0
            self.stopped_at = now
            return True
        return False


class FirmwareBank:
    """Robots sharing one radio channel, fed bytes from the dongle. Thread-safe."""

    def __init__(
        self,
        addresses: Iterable[int],
        *,
        watchdog: float = WATCHDOG,
        max_wheel_steps: int = 1000,
        record: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.robots = {
            int(a): RobotFirmware(
                int(a), watchdog=watchdog, max_wheel_steps=max_wheel_steps, record=record
            )
            for a in addresses
        }
        self.parser = FrameParser()
        self.clock = clock
        self.lock = threading.Lock()
        self.foreign_records = 0  # records for addresses not in this bank
        # no watchdog can fire before this time (s): the stream host ticks the bank every few
        # ms, and 200 robots' checks each time cost more than the rest of the firmware
        self._quiet_until = -math.inf

    def feed(self, data: bytes, now: float | None = None) -> int:
        """Parse bytes, apply valid frames; returns the number of records acted on."""
        with self.lock:
            now = self.clock() if now is None else now
            acted = 0
            for seq, records in self.parser.feed(data):
                for rec in records:
                    robot = self.robots.get(rec.address)
                    if robot is None:
                        self.foreign_records += 1
                    elif robot.apply(seq, rec, now):
                        acted += 1
            if acted:
                self._quiet_until = -math.inf  # a robot restarted: check at the next tick
            return acted

    def tick(self, now: float | None = None) -> None:
        """Run every robot's watchdog at ``now`` (default the bank's clock)."""
        with self.lock:
            now = self.clock() if now is None else now
            if now < self._quiet_until:
                return
            quiet = math.inf
            for robot in self.robots.values():
                robot.check_watchdog(now)
                if robot.stopped_at is None:  # running on a valid frame: its deadline
                    quiet = min(quiet, robot.last_valid + robot.watchdog)
            self._quiet_until = quiet

    def wheel_steps(self, addresses: Iterable[int]) -> np.ndarray:
        """(n, 2) int32 [left, right] steps/s in the given order (the simulator's input)."""
        with self.lock:
            return np.array(
                [[self.robots[a].left, self.robots[a].right] for a in addresses], np.int32
            ).reshape(-1, 2)

    def led_matrices(self, addresses: Iterable[int]) -> np.ndarray:
        """(n, 3, 3, 3) uint8 LED matrices in the given order."""
        with self.lock:
            return np.stack([self.robots[a].leds for a in addresses]).astype(np.uint8)


class StreamHost:
    """Feeds a byte-stream consumer (``feed(bytes)`` + ``tick()``) from a file descriptor or
    socket in a background thread, ticking it every ``poll`` s even when no source is attached.

    ``attach(fd_or_socket)`` / ``detach()`` swap the source (a device vanishing and coming
    back). End of stream or a read error detaches the source, except EIO on a pty master (no
    one holds the slave open, e.g. the link between reconnections), which is waited out. Errors
    are counted in ``read_errors``; the thread never dies on bad input.
    """

    def __init__(self, consumer, *, poll: float = 0.005) -> None:  # noqa: ANN001 - duck typed
        self.consumer = consumer
        self.poll = poll
        self._source: int | object | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.bytes_read = 0
        self.read_errors = 0
        self.consumer_errors = 0
        self._thread = threading.Thread(target=self._run, name="stream host", daemon=True)

    def start(self, source: int | object | None = None) -> StreamHost:
        self._source = source
        self._thread.start()
        return self

    def attach(self, source: int | object) -> None:
        with self._lock:
            self._source = source

    def detach(self) -> None:
        """Stop reading the current source; returns once the reader no longer touches it."""
        with self._lock:
            self._source = None

    def _read(self, source: int | object) -> bytes:
        if isinstance(source, int):
            return os.read(source, 65536)
        return source.recv(65536)  # type: ignore[attr-defined]

    def _run(self) -> None:
        while not self._stop.is_set():
            idle = False
            with self._lock:
                source = self._source
                if source is not None:
                    try:
                        ready, _, _ = select.select([source], [], [], self.poll)
                        data = self._read(source) if ready else None
                        if data == b"":
                            self._source = None  # end of stream: the peer closed it
                    except (BlockingIOError, InterruptedError):
                        data = None
                    except (OSError, ValueError) as e:
                        self.read_errors += 1
                        data = None
                        if getattr(e, "errno", None) == errno.EIO:
                            # A pty master while nobody holds the slave open (the link is
                            # between reconnections): keep the source, wait for it to return.
                            idle = True
                        else:
                            log.warning("stream host read: %s", e)
                            self._source = None
                    if data:
                        self.bytes_read += len(data)
                        try:
                            self.consumer.feed(data)
                        except Exception:  # noqa: BLE001 - must never happen; count, keep going
                            self.consumer_errors += 1
                            log.exception("firmware consumer failed")
            if source is None or idle:
                self._stop.wait(self.poll)
            try:
                self.consumer.tick()
            except Exception:  # noqa: BLE001
                self.consumer_errors += 1
                log.exception("firmware tick failed")

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def __enter__(self) -> StreamHost:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
