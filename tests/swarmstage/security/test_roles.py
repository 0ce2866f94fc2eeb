"""The role table and the access control generated from it (swarmstage/security/roles.py):
docs/bus.md holds the same table; every role's rights are tried, key by key and verb by verb,
against a hub that enforces the generated policy (real zenoh, real TLS, loopback)."""

from __future__ import annotations

import re
import time
from pathlib import Path

import pytest
import zenoh

from swarmstage.bus import open_session
from swarmstage.config import BusConfig
from swarmstage.security.certs import init_ca
from swarmstage.security.roles import EVERY_KEY, ROLES, access_control, markdown_table

ROOT = Path(__file__).resolve().parents[3]
# every key of an arena (swarmstage.bus.Keys) and the liveliness tokens of every node
KEYS = (
    "camera/frame", "poses", "goals", "patterns", "cmd", "show", "show/state", "clock",
    "obstacles", "obstacles/anonymous", "sim/truth",
)  # fmt: skip
NODES = ("camera", "tracker", "planner", "radio", "sim", "monitor", "measure")
VERBS = ("put", "subscribe", "query", "queryable")


def test_docs_hold_the_generated_table():
    text = (ROOT / "docs" / "bus.md").read_text()
    assert markdown_table() in text


def test_the_policy_is_default_deny_with_one_subject_per_role():
    acl = access_control({"camera": ["camera.left"]})
    assert acl["enabled"] and acl["default_permission"] == "deny"
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert subjects["role-camera"] == ["camera", "camera.left"]
    assert set(subjects) == {f"role-{r}" for r in ROLES}
    ids = {r["id"] for r in acl["rules"]}
    for policy in acl["policies"]:
        assert set(policy["rules"]) <= ids
        role = policy["subjects"][0].removeprefix("role-")
        assert all(r.startswith(f"{role}-") for r in policy["rules"])
    assert all(r["permission"] == "allow" for r in acl["rules"])  # only allows: deny default


def _allowed(keys: tuple[str, ...], key: str) -> bool:
    ke = zenoh.KeyExpr(f"swarmstage/a/{key}")
    return any(zenoh.KeyExpr(f"swarmstage/a/{k}").includes(ke) for k in keys) or (EVERY_KEY in keys)


def _from_hub(query) -> bool:
    return query.payload is not None and query.payload.to_bytes() == b"from-hub"


def expected(role: str, verb: str, key: str) -> bool:
    r = ROLES[role]
    return _allowed(getattr(r, verb), key)


@pytest.fixture(scope="module")
def hub(tmp_path_factory):
    certs = tmp_path_factory.mktemp("certs")
    init_ca(certs)
    bus = BusConfig(security="mtls", certs=str(certs))
    from swarmstage.bus import free_port

    endpoint = f"tls/127.0.0.1:{free_port()}"
    with open_session(bus, "listen", endpoint, identity="router") as session:
        yield bus, endpoint, session


def _wait(pred, timeout=3.0) -> bool:
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


@pytest.mark.parametrize("role", [r for r in ROLES if r != "router"])
def test_each_role_can_do_exactly_its_row(hub, role):
    """Each key and verb tried by a client holding the role's certificate, witnessed by the
    hub's own session (which the policy does not filter): put (the hub hears it), subscribe
    (it hears the hub), query (the hub's queryable answers), queryable (it answers the hub),
    its liveliness tokens (the hub sees them) and watching the hub's token."""
    bus, endpoint, h = hub
    arena = f"t-{role}"
    full = {k: f"swarmstage/{arena}/{k}" for k in KEYS}
    heard_by_hub: set[str] = set()
    heard_by_role: set[str] = set()
    served_by_role: set[str] = set()
    hub_tokens: set[str] = set()
    role_sees_tokens: set[str] = set()
    entities = []
    for k, ke in full.items():
        entities.append(
            h.declare_subscriber(
                ke,
                lambda s, k=k: heard_by_hub.add(k) if s.payload.to_bytes() == role.encode() else 0,
            )
        )
        entities.append(
            h.declare_queryable(ke, lambda q, k=k: (q.reply(q.key_expr, b"hub"), q.drop()))
        )
    entities.append(
        h.liveliness().declare_subscriber(
            f"swarmstage/{arena}/alive/*",
            lambda s: hub_tokens.add(str(s.key_expr).rsplit("/", 1)[1]),
            history=True,
        )
    )
    hub_token = h.liveliness().declare_token(f"swarmstage/{arena}/alive/hub")
    with open_session(bus, "connect", endpoint, identity=role) as c:
        mine = []
        for k, ke in full.items():
            mine.append(
                c.declare_subscriber(
                    ke, lambda s, k=k: heard_by_role.add(k) if s.payload.to_bytes() == b"hub" else 0
                )
            )
            mine.append(
                c.declare_queryable(
                    ke,
                    lambda q, k=k: (
                        served_by_role.add(k) if _from_hub(q) else 0,
                        q.reply(q.key_expr, role.encode()),
                        q.drop(),
                    ),
                )
            )  # fmt: skip
        mine.append(
            c.liveliness().declare_subscriber(
                f"swarmstage/{arena}/alive/*",
                lambda s: role_sees_tokens.add(str(s.key_expr).rsplit("/", 1)[1]),
                history=True,
            )
        )
        tokens = [c.liveliness().declare_token(f"swarmstage/{arena}/alive/{n}") for n in NODES]
        query_answered: set[str] = set()
        got = {
            "put": heard_by_hub,
            "subscribe": heard_by_role,
            "query": query_answered,
            "queryable": served_by_role,
        }

        def every_allowed_done() -> bool:
            return all(k in got[verb] for verb in VERBS for k in KEYS if expected(role, verb, k))

        # declarations propagate asynchronously (slower on a loaded machine): try every verb in
        # rounds until all that the table allows has worked, then once more so that what it
        # forbids had as fair a chance to get through
        deadline, extra = time.monotonic() + 20.0, 1
        while extra >= 0 and time.monotonic() < deadline:
            extra -= int(every_allowed_done())
            for ke in full.values():
                c.put(ke, role.encode())
                h.put(ke, b"hub")
            for k, ke in full.items():
                for reply in c.get(ke, timeout=0.5):
                    if reply.ok is not None and reply.ok.payload.to_bytes() == b"hub":
                        query_answered.add(k)
            for ke in full.values():
                list(h.get(ke, payload=b"from-hub", timeout=0.5))
            _wait(lambda: False, 0.2)
        wrong = [
            (verb, k, k in got[verb])
            for verb in VERBS
            for k in KEYS
            if (k in got[verb]) != expected(role, verb, k)
        ]
        assert not wrong, f"{role}: (verb, key, could) differing from the table: {wrong}"
        want_tokens = set(ROLES[role].tokens)
        assert hub_tokens - {"hub"} == want_tokens, (role, hub_tokens)
        assert "hub" in role_sees_tokens  # every role may watch every token
        for t in tokens:
            t.undeclare()
        for e in mine:
            e.undeclare()
    hub_token.undeclare()
    for e in entities:
        e.undeclare()


def test_the_row_keys_are_real_keys():
    """Every key a row names is a key of swarmstage.bus.Keys (no typo grants nothing)."""
    from swarmstage.bus import keys

    k = keys("a")
    real = {
        getattr(k, f).removeprefix("swarmstage/a/")
        for f in ("frame", "poses", "goals", "patterns", "cmd", "show", "show_state", "clock",
                  "obstacles", "anonymous", "truth")
    }  # fmt: skip
    assert real == set(KEYS)
    for role in ROLES.values():
        for verb in VERBS:
            for key in getattr(role, verb):
                if key == EVERY_KEY:
                    continue
                assert any(_allowed((key,), r) for r in real), (role.name, verb, key)
                assert re.fullmatch(r"[a-z/*]+", key)
