"""The zenoh bus: key expressions, session configuration, liveliness
(docs/architecture.md section 7).

Topology of a run: the first session listens on the configured endpoint (default
``tcp/127.0.0.1:7447``); every other session connects there. Connecting peers also listen on an
ephemeral loopback port (``tcp/127.0.0.1:0``) so that zenoh's gossip can join them into a full
mesh: in zenoh 1.x a peer does not forward between two other peers, so without that extra listener
two connecting peers would not see each other's publications. Clients (mode "client", e.g. an
outside tool) connect to the listening session and see every key through it.

Only loopback endpoints are accepted by :func:`zenoh_config`; a lab network (TLS, access control)
uses a full zenoh config file (``BusConfig.config_file``, example ``config/zenoh-lab.json5``),
which is loaded as it is.
"""

from __future__ import annotations

import contextlib
import json
import logging
import re
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import zenoh

from swarmstage.config import BusConfig

log = logging.getLogger(__name__)

ROOT = "swarmstage"
_NAME = re.compile(r"^[A-Za-z0-9_.-]+$")  # one key-expression chunk without wildcards
_LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")
Role = Literal["listen", "connect"]


class BusError(ValueError):
    """A bus setting is wrong (bad arena or node name, non-loopback endpoint, ...)."""


# --------------------------------------------------------------------------------------------
# Keys


@dataclass(frozen=True)
class Keys:
    """The key expressions of one arena (docs/architecture.md section 7)."""

    arena: str
    frame: str  # camera/frame: FrameMsg, camera node or simrobots -> tracker, monitor
    poses: str  # PosesMsg, tracker -> planner, monitor
    goals: str  # GoalsMsg, planner -> monitor
    patterns: str  # PatternsMsg, planner -> monitor (outlines of the current step)
    cmd: str  # CommandsMsg, planner -> radio / simrobots
    show: str  # queryable: ShowRequest -> ShowReply, operator -> planner
    show_state: str  # ShowReply, planner -> listeners: the show's state after each change
    clock: str  # ClockMsg, simrobots -> all
    obstacles: str  # ObstaclesMsg, motion capture / the simulator's intruders -> planner, monitor
    anonymous: str  # ObstaclesMsg under obstacles/: the tracker's robots without an ID -> planner
    truth: str  # PosesMsg (frame = control tick), simulator -> measurement: the true poses
    alive_all: str  # every liveliness token of the arena

    def alive(self, node: str) -> str:
        """The liveliness token key of one node."""
        return f"{ROOT}/{self.arena}/alive/{check_name(node, 'node name')}"

    def node_of(self, alive_key: str) -> str:
        """The node name of a liveliness key (inverse of :meth:`alive`)."""
        prefix = f"{ROOT}/{self.arena}/alive/"
        if not alive_key.startswith(prefix):
            raise BusError(f"{alive_key!r} is not a liveliness key of arena {self.arena!r}")
        return alive_key[len(prefix) :]


def check_name(name: str, what: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise BusError(f"{what} {name!r}: use letters, digits, '_', '-', '.' (no '/', '*', '$')")
    return name


def keys(arena: str = "arena0") -> Keys:
    """Key expressions for an arena (``ArenaConfig.name``)."""
    base = f"{ROOT}/{check_name(arena, 'arena name')}"
    return Keys(
        arena=arena,
        frame=f"{base}/camera/frame",
        poses=f"{base}/poses",
        goals=f"{base}/goals",
        patterns=f"{base}/patterns",
        cmd=f"{base}/cmd",
        show=f"{base}/show",
        show_state=f"{base}/show/state",
        clock=f"{base}/clock",
        obstacles=f"{base}/obstacles",
        anonymous=f"{base}/obstacles/anonymous",
        truth=f"{base}/sim/truth",
        alive_all=f"{base}/alive/*",
    )


# --------------------------------------------------------------------------------------------
# Config and sessions


def check_loopback(endpoint: str) -> str:
    """``tcp/127.0.0.1:PORT`` (or udp, localhost, [::1]) -> the endpoint; anything else is
    a BusError: the built-in config never talks to another machine."""
    m = re.match(r"^(tcp|udp)/(.+):(\d+)$", endpoint)
    if m and m.group(2) in _LOOPBACK_HOSTS and not 0 <= int(m.group(3)) <= 65535:
        raise BusError(f"endpoint {endpoint!r}: port {m.group(3)} is out of range (0-65535)")
    if not m or m.group(2) not in _LOOPBACK_HOSTS:
        raise BusError(
            f"endpoint {endpoint!r}: the built-in config only uses loopback "
            '(tcp/127.0.0.1:PORT); for a lab network set bus.security = "mtls" (tls/HOST:PORT) '
            "or bus.config_file to a zenoh config"
        )
    return endpoint


def secured(bus: BusConfig) -> bool:
    """The bus runs mutual TLS with role certificates (``[bus] security = "mtls"``)."""
    return bus.security == "mtls"


def tls_endpoint(endpoint: str) -> str:
    """The ``tls/`` endpoint of ``endpoint`` (``tcp/H:P`` -> ``tls/H:P``): with mTLS every
    endpoint is TLS, on loopback too. Any host is accepted (the lab network's option, which
    the certificates' host names must cover); udp has no TLS (BusError)."""
    m = re.match(r"^(tcp|tls|udp)/(.+):(\d+)$", endpoint)
    if not m or not 0 <= int(m.group(3)) <= 65535:
        raise BusError(f"endpoint {endpoint!r}: expected tls/HOST:PORT")
    if m.group(1) == "udp":
        raise BusError(f"endpoint {endpoint!r}: mTLS needs a tcp/tls endpoint, not udp")
    return f"tls/{m.group(2)}:{m.group(3)}"


def zenoh_config(
    bus: BusConfig,
    *,
    role: Role = "connect",
    endpoint: str | None = None,
    identity: str | None = None,
    router: bool = False,
) -> zenoh.Config:
    """A zenoh config for one session of a run.

    role "listen": the run's first session, listening on ``endpoint`` (default ``bus.listen``);
    role "connect": every other session, connecting there (peers also listen on an ephemeral
    loopback port so the mesh forms, see the module doc). Multicast scouting as in ``bus``
    (default off).

    With ``bus.security == "mtls"`` (:func:`secured_config`): TLS on every session with the
    certificate of ``identity`` (a role, or ``role.NAME``), the listening session enforcing
    the role table's access control, every other session a client of it. ``router``: the
    listening session is a zenoh router (``swarmstage router``) rather than a peer.

    If ``bus.config_file`` is set, the listening session loads that file unchanged (the lab
    network option: TLS endpoints, access control). It must also listen on ``bus.listen``
    (loopback): the run's other sessions on the lab PC still connect there with the built-in
    config.
    """
    if secured(bus):
        return secured_config(bus, role=role, endpoint=endpoint, identity=identity, router=router)
    if bus.config_file and role == "listen":
        path = Path(bus.config_file)
        if not path.is_file():
            raise BusError(f"bus.config_file {str(path)!r}: file not found")
        try:
            return zenoh.Config.from_file(str(path))
        except Exception as e:  # zenoh raises ZError with the parser's message
            raise BusError(f"bus.config_file {str(path)!r}: not a valid zenoh config: {e}") from e
    if role not in ("listen", "connect"):
        raise BusError(f"role must be 'listen' or 'connect', got {role!r}")
    if bus.mode not in ("peer", "client"):
        raise BusError(f"bus.mode must be 'peer' or 'client', got {bus.mode!r}")
    if bus.mode == "client" and role == "listen":
        raise BusError("a client session cannot listen; the first session of a run is a peer")
    endpoint = check_loopback(endpoint or bus.listen)
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(bus.mode))
    config.insert_json5("scouting/multicast/enabled", json.dumps(bool(bus.multicast_scouting)))
    if role == "listen":
        config.insert_json5("listen/endpoints", json.dumps([endpoint]))
        config.insert_json5("connect/endpoints", "[]")
    else:
        config.insert_json5("connect/endpoints", json.dumps([endpoint]))
        # zenoh's default peer listener is tcp/[::]:0 (every interface): keep it on loopback.
        ephemeral = ["tcp/127.0.0.1:0"] if bus.mode == "peer" else []
        config.insert_json5("listen/endpoints", json.dumps(ephemeral))
    return config


def secured_config(
    bus: BusConfig,
    *,
    role: Role = "connect",
    endpoint: str | None = None,
    identity: str | None = None,
    router: bool = False,
) -> zenoh.Config:
    """The mTLS config of one session (docs/bus.md "Security").

    The listening session (a peer, or a router with ``router``) listens on the ``tls/``
    endpoint only, presents ``identity``'s certificate, requires a client certificate signed
    by the lab CA (``enable_mtls``) and enforces the access control generated from the role
    table (swarmstage.security.roles.access_control) for every CN of the certificate folder.
    Every other session is a zenoh **client** of it: all traffic passes the session that
    enforces the policy (peers would mesh directly, around it)."""
    from swarmstage.security.certs import CertError, folder_common_names, role_files

    if not identity:
        raise BusError("an mTLS session needs a role certificate (identity), got none")
    if not bus.certs:
        raise BusError('bus.security = "mtls" needs bus.certs (the certificate folder)')
    try:
        ca, cert, key = role_files(bus.certs, identity)
    except CertError as e:
        raise BusError(str(e)) from None
    endpoint = tls_endpoint(endpoint or bus.listen)
    config = zenoh.Config()
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("scouting/gossip/enabled", "false")
    tls = "transport/link/tls"
    config.insert_json5(f"{tls}/root_ca_certificate", json.dumps(str(ca)))
    config.insert_json5(f"{tls}/enable_mtls", "true")
    config.insert_json5(f"{tls}/connect_certificate", json.dumps(str(cert)))
    config.insert_json5(f"{tls}/connect_private_key", json.dumps(str(key)))
    if role == "listen":
        from swarmstage.security.roles import access_control

        config.insert_json5("mode", json.dumps("router" if router else "peer"))
        config.insert_json5("listen/endpoints", json.dumps([endpoint]))
        config.insert_json5("connect/endpoints", "[]")
        config.insert_json5(f"{tls}/listen_certificate", json.dumps(str(cert)))
        config.insert_json5(f"{tls}/listen_private_key", json.dumps(str(key)))
        policy = access_control(folder_common_names(bus.certs))
        config.insert_json5("access_control", json.dumps(policy))
    elif role == "connect":
        config.insert_json5("mode", json.dumps("client"))
        config.insert_json5("connect/endpoints", json.dumps([endpoint]))
        config.insert_json5("listen/endpoints", "[]")
    else:
        raise BusError(f"role must be 'listen' or 'connect', got {role!r}")
    return config


@contextlib.contextmanager
def open_session(
    bus: BusConfig,
    role: Role | Literal["auto"] = "connect",
    endpoint: str | None = None,
    *,
    identity: str | None = None,
    router: bool = False,
) -> Iterator[zenoh.Session]:
    """``with open_session(bus, "listen") as session: ...`` -- closes the session on exit (a
    live callback subscriber would otherwise keep the interpreter from exiting).

    role "listen": an endpoint already in use is a BusError naming it (never a silent move to
    another port). role "auto" (a ``swarmstage node`` started on its own): listen if nobody
    listens on the endpoint yet, else connect. A connecting peer whose listener is not up yet
    keeps retrying in the background, so nodes may start in any order.

    identity: with ``bus.security == "mtls"``, the certificate (role or ``role.NAME``) this
    session presents; router: the listening session is a zenoh router (``swarmstage router``).
    """
    if role == "auto":
        role = "connect" if _someone_listens(endpoint or bus.listen) else "listen"
        if bus.mode == "client":
            role = "connect"
    config = zenoh_config(bus, role=role, endpoint=endpoint, identity=identity, router=router)
    where = endpoint or bus.listen
    if secured(bus):
        where = tls_endpoint(where)
        if role == "listen":
            from swarmstage.security.refusals import watch_refusals

            watch_refusals()
    try:
        session = zenoh.open(config)
    except Exception as e:
        if role == "listen" and "already in use" in str(e).lower():
            raise BusError(
                f"cannot open a zenoh session: endpoint {where} is already in use (another "
                "swarmstage run, or another program, listens there): stop it, or choose another "
                "endpoint (--endpoint tcp/127.0.0.1:PORT, or bus.listen in config/bus.toml)"
            ) from None
        if secured(bus):
            raise BusError(
                f"cannot open an mTLS zenoh session ({role} {where} as {identity!r}): {e} "
                "(is the run or router up there? is its certificate from the same lab CA, "
                "not expired, and does it name this host?)"
            ) from e
        raise BusError(f"cannot open a zenoh session ({role} {where}): {e}") from e
    try:
        yield session
    finally:
        session.close()


def _someone_listens(endpoint: str) -> bool:
    m = re.match(r"^(?:tcp|tls)/(.+):(\d+)$", endpoint)
    if not m:
        return False  # udp: cannot probe, listen
    host = m.group(1).strip("[]")
    try:
        with socket.create_connection((host, int(m.group(2))), timeout=0.5):
            return True
    except OSError:
        return False


def port_free(endpoint: str) -> bool:
    """Whether a TCP listener could bind ``endpoint`` (tcp/127.0.0.1:PORT) right now."""
    m = re.match(r"^tcp/(.+):(\d+)$", check_loopback(endpoint))
    if not m:
        return True
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as zenoh's listener does
        try:
            s.bind((m.group(1).strip("[]").replace("localhost", "127.0.0.1"), int(m.group(2))))
        except OSError:
            return False
    return True


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now (for tests and ad-hoc runs)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loopback_endpoint(port: int | None = None) -> str:
    return f"tcp/127.0.0.1:{free_port() if port is None else port}"


# --------------------------------------------------------------------------------------------
# Liveliness


class AliveWatcher:
    """The set of nodes alive in an arena, from their liveliness tokens (with history, so nodes
    already up are reported at once). Thread-safe; ``on_change(node, alive)`` runs on a zenoh
    thread, so keep it short (e.g. put into a queue)."""

    def __init__(
        self,
        session: zenoh.Session,
        arena_keys: Keys,
        on_change: Callable[[str, bool], None] | None = None,
    ) -> None:
        self._keys = arena_keys
        self._alive: set[str] = set()
        self._cond = threading.Condition()
        self._on_change = on_change
        self._sub = session.liveliness().declare_subscriber(
            arena_keys.alive_all, self._on_sample, history=True
        )

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            node = self._keys.node_of(str(sample.key_expr))
        except BusError:
            return
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._cond:
            (self._alive.add if alive else self._alive.discard)(node)
            self._cond.notify_all()
        if self._on_change is not None:
            try:
                self._on_change(node, alive)
            except Exception:
                log.exception("liveliness callback failed for %s", node)

    @property
    def alive(self) -> frozenset[str]:
        with self._cond:
            return frozenset(self._alive)

    def wait_for(self, node: str, *, alive: bool = True, timeout: float = 5.0) -> bool:
        """Block until ``node`` is (or is no longer) alive; False on timeout."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while (node in self._alive) != alive:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return True

    def close(self) -> None:
        self._sub.undeclare()

    def __enter__(self) -> AliveWatcher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
