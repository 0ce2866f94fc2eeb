"""The safety path of every run: the operator stop, and the all-stop on the way out.

- The operator stop (``ShowRequest("stop")`` on the show queryable) is seen twice: the planner
  answers it (zero commands at once and from then on), and the radio's :class:`StopTap`, a
  second queryable that never answers, halts every robot on the spot (*stop now*) and keeps the
  radio's :class:`StopGate` closed until the next "next" / "goto" / "load", so neither a busy
  planner thread nor a tick computed before the stop can delay it or undo it.
- Shutdown (SIGINT / SIGTERM, a node failing, the camera stream or the show ending) first sends
  a stop request, ends the planner, then :func:`all_stop` sends SSR1 frames with the *stop now*
  flag to every robot of the fleet before the radio link closes (swarmstage.runner does it in
  that order); the robots' firmware watchdog (0.5 s) covers a PC that dies outright.
- The planner's own pose timeout (swarmstage.nodes.planner_node) stops every robot when poses
  stop coming.

The same path runs in simulation, where the radio writes to the simulated robots' pty.
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import numpy as np

log = logging.getLogger(__name__)


def stop_commands(addresses: np.ndarray, *, leds_off: bool = False) -> Any:
    """TickCommands: *stop now* and zero wheels for every address; LEDs off, or (default) as
    they are."""
    from radio.adapters import TickCommands

    n = int(np.asarray(addresses).shape[0])
    zeros = np.zeros(n, np.int64)
    return TickCommands(
        np.asarray(addresses, np.int64),
        zeros,
        zeros,
        np.zeros((n, 3, 3, 3), np.uint8),
        np.ones(n, bool),
        leds_valid=leds_off,
    )


class StopGate:
    """The radio's CommandSink with the operator stop in front of it.

    ``halt()`` (from the stop tap, on zenoh's thread) sends *stop now* to every robot at once
    and closes the gate: until ``release()`` (the operator's next / goto / load) every tick the
    radio node passes on goes out as *stop now* too, so no command the planner computed before
    it saw the stop can set a robot moving again. Sends from both threads are serialised.
    """

    def __init__(self, sink: Any, addresses: np.ndarray) -> None:
        self.sink = sink
        self.addresses = np.asarray(addresses, np.int64)
        self._lock = threading.Lock()
        self.closed = False
        self.halts = 0
        self.zeroed = 0  # ticks with motion in them that the closed gate turned into stops
        self.halted_at: float | None = None  # monotonic s the last halt() went out

    def send(self, commands: Any) -> None:
        with self._lock:
            if self.closed and not np.all(commands.stop):
                if np.any(commands.left) or np.any(commands.right):
                    self.zeroed += 1
                commands = stop_commands(commands.addresses)
            self.sink.send(commands)

    def halt(self) -> None:
        with self._lock:
            self.closed = True
            self.sink.send(stop_commands(self.addresses))
            self.halts += 1
            self.halted_at = time.monotonic()

    def release(self) -> None:
        with self._lock:
            self.closed = False

    def close(self) -> None:
        self.sink.close()


# the show-state reasons (planner.showrun.REASONS) of a step the operator started
OPERATOR_STARTS = ("next", "goto", "load")


class StopTap:
    """A second queryable on the show key that sees every operator request and never
    answers (the planner does: zenoh delivers a query to every matching queryable and the
    requester takes the replies there are). "stop" halts the gate right there, on zenoh's
    thread, whatever the planner thread is busy with (a step's Lloyd can take hundreds of ms);
    "next", "goto" and "load" release it.

    With ``state_key`` (the planner's show state) the tap also follows what the planner did:
    a query can miss the tap (a fresh operator session that has learned the planner's queryable
    but not yet this one), and a missed "goto" would otherwise leave the robots halted while
    the planner runs the step. A published "stopped" halts a gate that is open; a step the
    operator started (reason next / goto / load) releases a closed one."""

    def __init__(
        self, session: Any, key: str, gate: StopGate, state_key: str | None = None
    ) -> None:
        self.gate = gate
        self.stops = 0
        self.releases = 0
        self.rejected = 0
        self.state_halts = 0  # halts from the planner's show state (the stop query missed us)
        self.state_releases = 0  # releases from the planner's show state
        # show states from a session that is not the planner's are refused (a forged
        # "stopped" halted the robots for good; docs/bus.md "What the nodes refuse")
        self.foreign_states = 0
        self._session = session
        self._key = key
        self._planner: str | None = None  # zenoh id of the planner's session, when known
        self._asked = -1.0
        alive = key.rsplit("/", 1)[0] + "/alive/planner.ready"
        self._planner_sub = session.liveliness().declare_subscriber(
            alive, self._on_planner_alive, history=True
        )
        self._queryable = session.declare_queryable(key, self._on_query)
        self._state_sub = (
            None if state_key is None else session.declare_subscriber(state_key, self._on_state)
        )

    def _on_state(self, sample: Any) -> None:
        from swarmstage.messages import PayloadError, ShowReply

        try:
            try:
                reply = ShowReply.decode(sample.payload.to_bytes())
            except PayloadError:
                self.rejected += 1
                return
            if not self._from_planner(sample):
                return
            if reply.state == "stopped" and not self.gate.closed:
                self.gate.halt()
                self.state_halts += 1
            elif reply.state != "stopped" and reply.message in OPERATOR_STARTS and self.gate.closed:
                self.gate.release()
                self.state_releases += 1
        except Exception:  # noqa: BLE001 - never kill zenoh's thread
            log.exception("stop tap failed on a show state")

    def _from_planner(self, sample: Any) -> bool:
        """Whether a show state comes from the planner's session: its source zenoh id is the
        one that answers the show queryable (learnt when the planner's ready token appears,
        asked again when a state comes from another session). A refusal is counted and
        logged once."""
        from swarmstage.security.guards import source_zid

        src = source_zid(sample)
        if src is not None and src == self._planner:
            return True
        self.foreign_states += 1
        if self.foreign_states == 1:
            log.warning(
                "stop tap: refused a show state from session %s, not the planner's (%s) "
                "(counted; logged once)",
                src, self._planner,
            )  # fmt: skip
        self._refresh()
        return False

    def _refresh(self) -> None:
        """Ask (without waiting) who answers the show queryable: the planner's zenoh id."""
        from swarmstage.messages import ShowRequest

        now = time.monotonic()
        if now - self._asked < 0.5:
            return
        self._asked = now
        try:
            self._session.get(
                self._key, self._on_status, payload=ShowRequest("status").encode(), timeout=1.0
            )
        except Exception:  # noqa: BLE001 - asked again with the next state
            log.debug("stop tap: status request failed", exc_info=True)

    def _on_status(self, reply: Any) -> None:
        from swarmstage.messages import PayloadError, ShowReply

        try:
            ShowReply.decode(reply.ok.payload.to_bytes())
            rid = reply.replier_id
        except (PayloadError, AttributeError, TypeError, ValueError):
            return
        if rid is not None:
            self._planner = str(rid.zid)

    def _on_planner_alive(self, sample: Any) -> None:
        import zenoh

        if sample.kind == zenoh.SampleKind.PUT:
            self._asked = -1.0
            self._refresh()

    def _on_query(self, query: Any) -> None:
        from swarmstage.messages import PayloadError, ShowRequest

        try:
            payload = query.payload
            try:
                req = ShowRequest.decode(payload.to_bytes() if payload is not None else b"")
            except PayloadError:
                self.rejected += 1  # the planner answers it with the error
                return
            if req.command == "stop":
                self.gate.halt()
                self.stops += 1
            elif req.command in ("next", "goto", "load"):
                self.gate.release()
                self.releases += 1
        except Exception:  # noqa: BLE001 - never kill zenoh's thread; the planner still stops
            log.exception("stop tap failed")
        finally:
            query.drop()

    def close(self) -> None:
        self._planner_sub.undeclare()
        self._queryable.undeclare()
        if self._state_sub is not None:
            self._state_sub.undeclare()


def ssr1_link(sink: Any) -> Any:
    """The SSR1 dongle's SerialLink behind a sink (Ssr1Sink, or a RoutedSink's default)."""
    for candidate in (sink, getattr(sink, "default", None)):
        link = getattr(candidate, "link", None)
        if link is not None and hasattr(link, "ticks"):
            return link
    return None


class SafeRadio:
    """The radio node (``radio``: swarmstage.nodes.radio_node.RadioNode) with its stop gate
    and tap; closing it closes the tap, then the node's subscriptions (no more commands in),
    then the link."""

    def __init__(self, radio: Any, gate: StopGate, tap: StopTap) -> None:
        self.radio = radio
        self.gate = gate
        self.tap = tap

    def close(self) -> None:
        self.tap.close()
        self.radio.node.close()
        self.radio.close()


def all_stop(radio: SafeRadio, repeats: int) -> bool:
    """*Stop now*, LEDs off, to every robot of the fleet, ``repeats`` times (a frame lost on
    the radio is covered by the next); True when it went out. Never raises: when it fails the
    robots' watchdog stops them within 0.5 s of their last frame."""
    link = ssr1_link(radio.gate.sink)
    before = link.ticks if link is not None else 0
    try:
        for k in range(repeats):
            if k:
                time.sleep(0.01)
            radio.gate.send(stop_commands(radio.gate.addresses, leds_off=True))
    except Exception:  # noqa: BLE001 - the firmware watchdog still stops them
        log.exception("all-stop failed; the robots' watchdog stops them within 0.5 s")
        return False
    if link is not None and link.ticks == before:
        log.error(
            "all-stop not delivered: radio link %s is down (%s); the robots' watchdog "
            "stops them within 0.5 s of their last frame",
            link.url, link.last_error or "not open",
        )  # fmt: skip
        return False
    log.info("all-stop sent to %d robots", radio.gate.addresses.shape[0])
    return True
