"""Refusals of the secured bus, logged once with the peer (docs/bus.md "Security").

zenoh enforces the TLS handshake and the access-control policy in Rust and reports what it
refused only in its own log (written to the process's standard output). The session that
enforces the policy (the run's listening session, or ``swarmstage router``) calls
:func:`watch_refusals` once: zenoh's log goes into a pipe that a thread reads; the lines that
report a refusal become one ``swarmstage.bus.refusals`` warning each, the rest is dropped
(Python's own ``sys.stdout`` is re-pointed at the real standard output first, so ``print``
is unaffected).

- An access-control refusal names the peer: certificate CN and zenoh id, the verb and the key
  (``refused operator.x (zenoh id 3f..): Put (ingress) on swarmstage/arena0/cmd``), logged once
  per peer, verb and key.
- A refused TLS handshake (no certificate, another CA, an expired one, plain TCP on the TLS
  port): zenoh 1.10 logs the reason but not the peer's address; logged once per reason per
  10 s with the number of further ones.
"""

from __future__ import annotations

import io
import logging
import os
import re
import sys
import threading
import time
from dataclasses import dataclass, field

log = logging.getLogger("swarmstage.bus.refusals")

# zenoh's tracing filter: warnings, the TLS link's handshake failures, the ACL's decisions
ZENOH_LOG = "warn,zenoh_link_tls=warn,zenoh::net::routing::interceptor::access_control=trace"
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_ACL = re.compile(
    r"access_control: (Using cached result: )?(\w+) (?:on (\S+) )?is (un)?authorized to (.+?) "
    r"\((ingress|egress)\) on (\S+)"
)
_CN = re.compile(r"CertCommonName\(([^)]*)\)")
_CACHE = re.compile(
    r"access_control: ACL \((?:ingress|egress)\): caching permissions for `([^`]*)`"
)
_TLS = re.compile(r"zenoh_link_tls::unicast: (.*?)(?:\. Hint:.*)?$")
# A key expression a peer declares makes zenoh decide every verb on it at once ("caching
# permissions"): those decisions are not attempts (RefusalReader). What the peer then sends is
# decided from that cache ("Using cached result", the zenoh id only) or directly (an undeclared
# key): attempts.


@dataclass
class RefusalStats:
    """What was refused since the watch started: ACL refusals per (CN, verb, key), TLS
    handshakes refused per reason."""

    acl: dict[tuple[str, str, str], int] = field(default_factory=dict)
    tls: dict[str, int] = field(default_factory=dict)
    lines: int = 0


stats = RefusalStats()
_started = False
_write_end: int | None = None
_lock = threading.Lock()


def watch_refusals() -> bool:
    """Start the watch (once per process; a later call only re-points standard output at the
    pipe if something else moved it, e.g. a test runner's capture). False when zenoh's log was
    set up already by someone else (then zenoh logs as it was told, to standard output)."""
    global _started, _write_end
    with _lock:
        if _started:
            if _write_end is not None and os.fstat(1).st_ino != os.fstat(_write_end).st_ino:
                sys.stdout.flush()
                os.dup2(_write_end, 1)
            return True
        _started = True
        import zenoh

        try:
            real_stdout = os.dup(1)
            read_end, _write_end = os.pipe()
            sys.stdout.flush()
            os.dup2(_write_end, 1)
            sys.stdout = io.TextIOWrapper(
                io.FileIO(real_stdout, "w"), line_buffering=True, encoding="utf-8"
            )
        except OSError as e:
            log.warning("cannot watch zenoh's log for refusals: %s", e)
            return False
        threading.Thread(target=_read, args=(read_end,), name="bus refusals", daemon=True).start()
        try:
            zenoh.init_log_from_env_or(os.environ.get("SWARMSTAGE_ZENOH_LOG", ZENOH_LOG))
        except Exception as e:  # noqa: BLE001 - already initialised
            log.info("zenoh's log was set up before: %s", e)
            return False
        return True


_THREAD = re.compile(r"ThreadId\((\d+)\)")


class RefusalReader:
    """zenoh's log, line by line -> the refusals (one :func:`_acl` / :func:`_tls` call each).

    A peer that declares a key expression makes zenoh decide every verb on it at once: a
    "caching permissions" line, then one decision per verb, on the same zenoh thread and for
    the one peer. Those decisions are not attempts, whatever they say: a monitor subscribing
    to ``cmd`` is told it may not Put there. The batch ends at the first line on that thread
    that is not one of its decisions (another peer's, another key's, or one "Using cached
    result"); what follows is decided per attempt and logged.
    """

    def __init__(self) -> None:
        self.tls_last: dict[str, float] = {}
        self.tls_quiet: dict[str, int] = {}
        self.batch: dict[str, list] = {}  # zenoh thread -> [key, zenoh id or None]
        self.names: dict[str, str] = {}  # zenoh id -> certificate CN

    def line(self, line: str) -> None:
        t = _THREAD.search(line)
        thread = t.group(1) if t else ""
        m = _CACHE.search(line)
        if m:
            self.batch[thread] = [m.group(1), None]
            return
        m = _ACL.search(line)
        if m:
            from_cache, zid, subject, denied, verb, flow, key = m.groups()
            cn = _CN.search(subject or "")
            if cn:
                self.names[zid] = cn.group(1)
            b = self.batch.get(thread)
            if b is not None:
                if not from_cache and b[0] == key and b[1] in (None, zid):
                    b[1] = zid
                    return  # one of the batch's decisions
                del self.batch[thread]
            if not denied or flow != "ingress":
                return  # the hub not forwarding to a peer is not the peer's attempt
            verb = verb.replace("Declare/Undeclare ", "Declare ")
            _acl(self.names.get(zid, "?"), zid, verb, key)
            return
        m = _TLS.search(line)
        if m and (" WARN" in line or "ERROR" in line):
            _tls(m.group(1), self.tls_last, self.tls_quiet)


def _read(fd: int) -> None:
    reader = RefusalReader()
    # every line zenoh logged, for diagnosis (docs/bus.md "Security")
    copy_path = os.environ.get("SWARMSTAGE_ZENOH_LOG_COPY")
    copy = open(copy_path, "a", encoding="utf-8") if copy_path else None  # noqa: SIM115
    with os.fdopen(fd, "r", encoding="utf-8", errors="replace") as pipe:
        for raw in pipe:
            line = _ANSI.sub("", raw.rstrip("\n"))
            if copy is not None:
                copy.write(line + "\n")
                copy.flush()
            try:
                reader.line(line)
            except Exception:  # noqa: BLE001 - never stop reading (zenoh would block)
                continue


def _acl(cn: str, zid: str, verb: str, key: str) -> None:
    k = (cn, verb, key)
    with _lock:
        stats.lines += 1
        seen = k in stats.acl
        stats.acl[k] = stats.acl.get(k, 0) + 1
    if not seen:
        from swarmstage.security.certs import role_of

        log.warning(
            "bus: refused %s (zenoh id %s): %s on %s (not in role %s's row, docs/bus.md)",
            cn, zid, verb, key, role_of(cn),
        )  # fmt: skip


def _tls(reason: str, last: dict[str, float], quiet: dict[str, int]) -> None:
    with _lock:
        stats.lines += 1
        stats.tls[reason] = stats.tls.get(reason, 0) + 1
    if reason == "tls handshake eof":
        # a TCP connection closed before any TLS (a port probe: swarmstage's own "is anyone
        # listening there?" makes one)
        log.debug("bus: a TCP connection closed before the TLS handshake (a port probe)")
        return
    now = time.monotonic()
    if now - last.get(reason, -1e9) < 10.0:
        quiet[reason] = quiet.get(reason, 0) + 1
        return
    more = quiet.pop(reason, 0)
    last[reason] = now
    log.warning(
        "bus: refused a TLS connection (%s): no certificate, one from another CA, an expired "
        "one, or plain TCP%s",
        reason, f" ({more} more like it in the last 10 s)" if more else "",
    )  # fmt: skip
