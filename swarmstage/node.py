"""The node framework: a thin wrapper of one zenoh session around a core (planner, tracker,
radio, simulator, monitor).

Threading model
---------------
zenoh delivers samples and queries on its own threads. A :class:`Node` does only two things
there: decode the payload with the subscription's message class (pure, fast, never raises: a
payload that does not parse is counted per key and logged, rate-limited) and put the decoded
message into the node's inbox. Every handler runs later on the node's own thread, the one that
calls :meth:`Node.spin_once` / :meth:`Node.spin` / :meth:`Node.spin_until`. So a node's state
is touched by one thread only, and whatever logs to rerun (whose time is thread-local) does it
from that thread.

The inbox is bounded (``inbox_size``); when it is full the newest message is dropped and counted
(``dropped``). A subscription with ``latest_only=True`` (camera frames, poses for a slow
consumer) keeps at most one pending message: a newer one replaces it (counted as
``superseded``), so a slow node never works through a backlog of stale frames.

A handler that raises is a bug, but it must not stop the node: it is counted (``errors``) and
logged with its traceback, rate-limited, and the node carries on.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, Self, TypeVar

import zenoh

from swarmstage.bus import AliveWatcher, BusError, Keys, check_name
from swarmstage.messages import PayloadError

log = logging.getLogger(__name__)


class Message(Protocol):
    def encode(self) -> bytes: ...

    @classmethod
    def decode(cls, data: Any) -> Self: ...


M = TypeVar("M", bound=Message)
R = TypeVar("R", bound=Message)


@dataclass
class KeyCounters:
    """Per-key traffic counters of a node (plain ints; read them through Node.counters())."""

    received: int = 0  # decoded and queued
    rejected: int = 0  # did not parse (PayloadError) -- counted, logged, skipped
    dropped: int = 0  # inbox full
    superseded: int = 0  # replaced by a newer message before handling (latest_only)
    handled: int = 0  # handler ran and returned
    errors: int = 0  # handler raised
    published: int = 0
    queries: int = 0  # queries answered (queryable keys)


class RateLimitedLog:
    """Log a recurring problem at most once per ``period`` seconds per topic, with how many
    repeats were suppressed in between."""

    def __init__(self, logger: logging.Logger, period: float = 5.0) -> None:
        self._logger = logger
        self._period = period
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self._lock = threading.Lock()

    def __call__(self, level: int, topic: str, text: str, *, exc_info: bool = False) -> bool:
        now = time.monotonic()
        with self._lock:
            last = self._last.get(topic)
            if last is not None and now - last < self._period:
                self._suppressed[topic] = self._suppressed.get(topic, 0) + 1
                return False
            self._last[topic] = now
            skipped = self._suppressed.pop(topic, 0)
        more = f" ({skipped} similar suppressed)" if skipped else ""
        self._logger.log(level, "%s%s", text, more, exc_info=exc_info)
        return True


@dataclass
class _Subscription:
    key: str
    decode: Callable[[Any], Any]
    handler: Callable[[Any], None]
    latest_only: bool
    zenoh_sub: Any = None


@dataclass
class _Served:
    key: str
    decode: Callable[[Any], Any]
    handler: Callable[[Any], Message]
    zenoh_queryable: Any = None


@dataclass
class _Item:
    key: str
    payload: Any  # the decoded message (None for latest_only keys: it waits in _pending)
    query: Any = None  # the zenoh Query to answer, for queryable keys


class Node:
    """One bus participant. Give it an open session (the caller owns the session's lifetime)
    and the arena's keys; it declares its liveliness token ``swarmstage/<arena>/alive/<name>``
    at once and undeclares everything on :meth:`close` (or leaving its ``with`` block)."""

    def __init__(
        self,
        name: str,
        session: zenoh.Session,
        arena_keys: Keys,
        *,
        inbox_size: int = 1024,
        log_period: float = 5.0,
    ) -> None:
        self.name = check_name(name, "node name")
        self.session = session
        self.keys = arena_keys
        self._inbox: queue.Queue[_Item] = queue.Queue(maxsize=inbox_size)
        self._pending: dict[str, Any] = {}  # latest_only keys with a message in the inbox
        self._lock = threading.Lock()
        self._counters: dict[str, KeyCounters] = {}
        self._subs: dict[str, _Subscription] = {}
        self._served: dict[str, _Served] = {}
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._sn = 0  # source sequence number of this node's publications
        self._watchers: list[AliveWatcher] = []
        self._ratelog = RateLimitedLog(log, log_period)
        self._closed = False
        self.overruns = 0  # spin_periodic ticks that started more than a period late
        self.tick_errors = 0  # spin_periodic ticks whose callback raised
        self._token = session.liveliness().declare_token(arena_keys.alive(name))

    def mark_ready(self) -> None:
        """Declare ``alive/<name>.ready``: the node's core is built and subscribed, so what is
        published from now on reaches it (the simulator waits for this before tick 0)."""
        if getattr(self, "_ready_token", None) is None:
            self._ready_token = self.session.liveliness().declare_token(
                self.keys.alive(f"{self.name}.ready")
            )

    # ------------------------------------------------------------------ counters

    def _count(self, key: str) -> KeyCounters:
        c = self._counters.get(key)
        if c is None:
            c = self._counters.setdefault(key, KeyCounters())
        return c

    def counters(self) -> dict[str, KeyCounters]:
        """A snapshot of the per-key counters."""
        with self._lock:
            return {k: KeyCounters(**vars(c)) for k, c in self._counters.items()}

    def counter(self, key: str) -> KeyCounters:
        with self._lock:
            return KeyCounters(**vars(self._count(key)))

    # ------------------------------------------------------------------ subscribe / serve

    def subscribe(
        self,
        key: str,
        message_type: type[M],
        handler: Callable[[M], None],
        *,
        latest_only: bool = False,
    ) -> None:
        """Deliver every ``message_type`` published on ``key`` to ``handler`` on the node's
        thread. One subscription per key."""
        if key in self._subs:
            raise BusError(f"node {self.name}: already subscribed to {key}")
        sub = _Subscription(key, message_type.decode, handler, latest_only)
        with self._lock:
            self._count(key)
        sub.zenoh_sub = self.session.declare_subscriber(
            key, lambda sample, sub=sub: self._on_sample(sub, sample)
        )
        self._subs[key] = sub

    def serve(self, key: str, request_type: type[M], handler: Callable[[M], Message]) -> None:
        """Answer queries on ``key``: decode the request payload as ``request_type``, call
        ``handler`` on the node's thread, reply with the encoded message it returns. A request
        that does not parse, or a handler that raises, gets an error reply (text)."""
        if key in self._served:
            raise BusError(f"node {self.name}: already serving {key}")
        served = _Served(key, request_type.decode, handler)
        with self._lock:
            self._count(key)
        served.zenoh_queryable = self.session.declare_queryable(
            key, lambda query, s=served: self._on_query(s, query)
        )
        self._served[key] = served

    def _on_sample(self, sub: _Subscription, sample: zenoh.Sample) -> None:
        # zenoh thread: decode, count, queue. Never raises.
        try:
            msg = sub.decode(sample.payload.to_bytes())
        except PayloadError as e:
            with self._lock:
                self._count(sub.key).rejected += 1
            self._ratelog(logging.WARNING, f"bad:{sub.key}", f"{self.name}: {sub.key}: {e}")
            return
        except Exception as e:  # a decoder bug must not kill the zenoh thread either
            with self._lock:
                self._count(sub.key).rejected += 1
            self._ratelog(
                logging.ERROR, f"bug:{sub.key}", f"{self.name}: {sub.key}: {e!r}", exc_info=True
            )
            return
        self._enqueue(sub.key, msg, latest_only=sub.latest_only)

    def _enqueue(self, key: str, msg: Any, *, latest_only: bool, query: Any = None) -> None:
        with self._lock:
            c = self._count(key)
            c.received += 1
            if latest_only and key in self._pending:
                self._pending[key] = msg
                c.superseded += 1
                return
            if latest_only:
                self._pending[key] = msg
            try:
                self._inbox.put_nowait(_Item(key, None if latest_only else msg, query))
            except queue.Full:
                c.dropped += 1
                if latest_only:
                    del self._pending[key]
                dropped = True
            else:
                dropped = False
        if dropped:
            self._ratelog(logging.WARNING, f"full:{key}", f"{self.name}: inbox full, dropped {key}")
            if query is not None:  # answer at once rather than let the requester time out
                query.reply_err(f"{self.name}: busy (inbox full), try again")
                query.drop()

    def _on_query(self, served: _Served, query: zenoh.Query) -> None:
        payload = query.payload
        try:
            request = served.decode(payload.to_bytes() if payload is not None else b"")
        except PayloadError as e:
            with self._lock:
                self._count(served.key).rejected += 1
            self._ratelog(logging.WARNING, f"bad:{served.key}", f"{self.name}: {served.key}: {e}")
            query.reply_err(str(e))
            query.drop()
            return
        self._enqueue(served.key, request, latest_only=False, query=query)

    # ------------------------------------------------------------------ publish

    def advertise(
        self, key: str, *, drop_when_congested: bool = False, express: bool = False
    ) -> None:
        """Declare the publisher of ``key`` with its QoS (optional: :meth:`publish` declares a
        blocking one on first use). ``drop_when_congested`` for frames (a late frame is worth
        nothing); the default blocks so commands and clock ticks are never dropped."""
        if key in self._publishers:
            return
        cc = zenoh.CongestionControl.DROP if drop_when_congested else zenoh.CongestionControl.BLOCK
        self._publishers[key] = self.session.declare_publisher(
            key, congestion_control=cc, express=express
        )

    def wait_matched(self, key: str, timeout: float = 5.0) -> bool:
        """Block until some subscriber anywhere on the bus matches ``key`` (declaring the
        publisher if needed); False on timeout. Subscriptions propagate asynchronously: a node
        that must not lose its first messages (the lockstep clock) waits for this."""
        self.advertise(key)
        publisher = self._publishers[key]
        deadline = time.monotonic() + timeout
        while True:
            status = publisher.matching_status
            if getattr(status, "matching", status):
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.005)

    def publish(self, key: str, msg: Message) -> None:
        """Encode ``msg`` and put it on ``key`` (call from the node's thread). The first
        publish declares the publisher: dropping when congested for camera frames, blocking for
        every other key (call :meth:`advertise` first to choose otherwise)."""
        if key not in self._publishers:
            self.advertise(key, drop_when_congested=key == self.keys.frame)
        publisher = self._publishers[key]
        # the source (this session's zenoh id): receivers can tell who sent it (the radio's
        # stop tap takes show states from the planner's session only; docs/bus.md)
        self._sn += 1
        publisher.put(msg.encode(), source_info=zenoh.SourceInfo(publisher.id, self._sn))
        with self._lock:
            self._count(key).published += 1

    # ------------------------------------------------------------------ the node's thread

    def spin_once(self, timeout: float | None = 0.0) -> bool:
        """Handle at most one queued message on the calling thread; wait up to ``timeout``
        seconds for one (None: forever). Returns whether a message was handled."""
        try:
            if timeout is not None and timeout <= 0:
                item = self._inbox.get_nowait()
            else:
                item = self._inbox.get(timeout=timeout)
        except queue.Empty:
            return False
        if item.query is not None:
            self._answer(item)
            return True
        sub = self._subs.get(item.key)
        if sub is None:  # unsubscribed meanwhile
            return True
        if sub.latest_only:
            with self._lock:
                msg = self._pending.pop(item.key, None)
            if msg is None:
                return True
        else:
            msg = item.payload
        try:
            sub.handler(msg)
        except Exception as e:
            self._handler_failed(item.key, e)
        else:
            with self._lock:
                self._count(item.key).handled += 1
        return True

    def _handler_failed(self, key: str, e: Exception) -> None:
        """A handler raised: a bug, counted and logged (rate-limited); the node carries on."""
        with self._lock:
            self._count(key).errors += 1
        self._ratelog(
            logging.ERROR,
            f"handler:{key}",
            f"{self.name}: handler for {key} raised {e!r}",
            exc_info=True,
        )

    def _answer(self, item: _Item) -> None:
        served = self._served.get(item.key)
        query = item.query
        try:
            if served is None:
                query.reply_err(f"{self.name}: no longer serving {item.key}")
                return
            try:
                reply = served.handler(item.payload)
                data = reply.encode()
            except Exception as e:
                self._handler_failed(item.key, e)
                query.reply_err(f"{self.name}: {e}")
                return
            query.reply(item.key, data)
            with self._lock:
                c = self._count(item.key)
                c.handled += 1
                c.queries += 1
        finally:
            query.drop()

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Handle messages until ``predicate()`` holds (checked after each one) or ``timeout``
        seconds pass. Returns the predicate's final value."""
        deadline = time.monotonic() + timeout
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0:
                return predicate()
            self.spin_once(left)
        return True

    def spin(self, stop: threading.Event, *, poll: float = 0.05) -> None:
        """Handle messages until ``stop`` is set (the node's main loop when it has nothing else
        to do; a node with its own timer calls spin_once between its steps instead)."""
        while not stop.is_set():
            self.spin_once(poll)

    def spin_periodic(
        self,
        period: float,
        on_tick: Callable[[int, float], None],
        stop: threading.Event,
        *,
        max_ticks: int | None = None,
    ) -> int:
        """The main loop of a node with its own wall-clock rate (the planner at 10 Hz on the
        lab PC): handle messages until each deadline, then call ``on_tick(tick, now)`` (now:
        monotonic s). Deadlines are absolute (no drift); a tick that starts more than one period
        late is counted in ``self.overruns`` and the schedule skips ahead instead of bursting.
        Returns the number of ticks run."""
        if not period > 0:
            raise ValueError(f"period must be > 0 s, got {period}")
        next_at = time.monotonic()
        tick = 0
        while not stop.is_set() and (max_ticks is None or tick < max_ticks):
            while True:
                left = next_at - time.monotonic()
                if left <= 0 or stop.is_set():
                    break
                self.spin_once(left)
            if stop.is_set():
                break
            now = time.monotonic()
            if now - next_at > period:
                self.overruns += 1
                next_at = now
            try:
                on_tick(tick, now)
            except Exception as e:
                self.tick_errors += 1
                self._ratelog(
                    logging.ERROR, "tick", f"{self.name}: tick {tick} raised {e!r}", exc_info=True
                )
            tick += 1
            next_at += period
        return tick

    def drain(self) -> int:
        """Handle every message queued right now; returns how many."""
        n = 0
        while self.spin_once(0.0):
            n += 1
        return n

    # ------------------------------------------------------------------ peers

    def watch_alive(self, on_change: Callable[[str, bool], None] | None = None) -> AliveWatcher:
        """The set of live nodes of the arena (closed with the node). ``on_change`` runs on a
        zenoh thread."""
        watcher = AliveWatcher(self.session, self.keys, on_change)
        self._watchers.append(watcher)
        return watcher

    # ------------------------------------------------------------------ lifetime

    def close(self) -> None:
        """Undeclare subscriptions, queryables, publishers, watchers and the liveliness token.
        The session stays open (its owner closes it)."""
        if self._closed:
            return
        self._closed = True
        for sub in self._subs.values():
            sub.zenoh_sub.undeclare()
        for served in self._served.values():
            served.zenoh_queryable.undeclare()
        for pub in self._publishers.values():
            pub.undeclare()
        for watcher in self._watchers:
            watcher.close()
        self._token.undeclare()
        self._subs.clear()
        self._served.clear()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def request(
    session: zenoh.Session,
    key: str,
    message: Message,
    reply_type: type[R],
    *,
    timeout: float = 2.0,
) -> R:
    """Send ``message`` to the queryable on ``key`` and return its decoded reply.

    Raises TimeoutError when nobody answers within ``timeout`` seconds, BusError when the
    queryable answers with an error, PayloadError when the reply does not parse.

    A session learns of the bus's queryables asynchronously after it connects, and a query
    sent before the route exists reaches nobody: a fresh session (an operator's
    ``swarmstage show stop``) first waits, within ``timeout``, until some queryable matches."""
    deadline = time.monotonic() + timeout
    wait_answerable(session, key, timeout)
    remaining = max(deadline - time.monotonic(), 0.05)
    replies = session.get(key, payload=message.encode(), timeout=remaining)
    for reply in replies:
        if reply.ok is not None:
            return reply_type.decode(reply.ok.payload.to_bytes())
        err = reply.err
        text = err.payload.to_string() if err is not None else "unknown error"
        raise BusError(f"{key}: {text}")
    raise TimeoutError(f"{key}: no reply within {timeout} s (is the node running?)")


def wait_answerable(session: zenoh.Session, key: str, timeout: float = 5.0) -> bool:
    """Block until some queryable on the bus matches ``key``; False after ``timeout`` s."""
    querier = session.declare_querier(key)
    try:
        deadline = time.monotonic() + timeout
        while not querier.matching_status.matching:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.005)
        return True
    finally:
        querier.undeclare()
