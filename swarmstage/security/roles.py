"""The role table of the secured bus and the zenoh access-control policy generated from it
(docs/bus.md "Security"; the complete table is in docs/bus.md, "The role table").

Keys are relative to ``swarmstage/<arena>/`` (the policy matches every arena: ``swarmstage/*/``).
A role's row says which keys it may put, subscribe to, query and serve (queryable), and whose
liveliness tokens it may declare; every role may watch every token. :func:`access_control` turns
the table into zenoh's ``access_control`` section, default deny, one subject per role matched by
the certificate common names of that role (``role`` and every ``role.NAME`` found in the
certificate folder). The table is written once, here; docs/bus.md's table is checked against it
(tests/swarmstage/security/test_roles.py) and the policy is generated, never hand-written.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

ROOT = "swarmstage/*"  # every arena


@dataclass(frozen=True)
class Role:
    """One row: keys relative to ``swarmstage/<arena>/`` (zenoh key expressions); ``tokens``:
    the node names whose liveliness tokens (``alive/NAME`` and ``alive/NAME.*``) it declares."""

    name: str
    put: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    query: tuple[str, ...] = ()
    queryable: tuple[str, ...] = ()
    tokens: tuple[str, ...] = ()
    note: str = ""


EVERY_KEY = "**"

ROLES: dict[str, Role] = {
    r.name: r
    for r in (
        Role("camera", put=("camera/frame",), subscribe=("clock",), tokens=("camera",)),
        Role(
            "tracker",
            put=("poses", "obstacles/anonymous"),
            subscribe=("camera/frame", "clock"),
            tokens=("tracker",),
        ),
        Role(
            "planner",
            put=("cmd", "goals", "patterns", "show/state", "clock"),
            subscribe=("poses", "obstacles/**", "clock"),
            queryable=("show",),
            tokens=("planner",),
            note="clock: on the lab PC the planner's wall-clock ticks (the monitor's timeline)",
        ),
        Role(
            "radio",
            subscribe=("cmd", "show/state", "clock"),
            query=("show",),
            queryable=("show",),
            tokens=("radio",),
            note="queryable show: its stop tap (swarmstage.safety.StopTap); query show: the "
            "tap's status request, to learn which session is the planner's",
        ),
        Role(
            "sim",
            put=("camera/frame", "clock", "sim/truth", "obstacles"),
            subscribe=("cmd", "goals", "patterns"),
            tokens=("sim",),
            note="goals, patterns: the simulator's monitor overlay",
        ),
        Role(
            "monitor",
            subscribe=(EVERY_KEY,),
            tokens=("monitor", "measure"),
            note="also the measurement listener (node measure)",
        ),
        Role("viewer", subscribe=(EVERY_KEY,)),
        Role("operator", subscribe=(EVERY_KEY,), query=("show",)),
        Role(
            "router",
            note="the session every other one connects to (swarmstage router, the lab run's "
            "listening session): it enforces the policy; zenoh filters links, not its own "
            "session",
        ),
    )
}
ROLE_NAMES: tuple[str, ...] = tuple(ROLES)

# the node of a run -> the role whose certificate its session presents
NODE_ROLES = {
    "camera": "camera",
    "tracker": "tracker",
    "planner": "planner",
    "radio": "radio",
    "sim": "sim",
    "monitor": "monitor",
    "measure": "monitor",
}


def check_role(role: str) -> str:
    if role not in ROLES:
        raise ValueError(f"no role {role!r} (roles: {', '.join(ROLE_NAMES)})")
    return role


def role_for_node(node: str) -> str:
    """The certificate role of a node's session (``measure`` -> ``monitor``)."""
    try:
        return NODE_ROLES[node]
    except KeyError:
        raise ValueError(
            f"no certificate role for node {node!r} (nodes: {', '.join(NODE_ROLES)})"
        ) from None


def full(keys: tuple[str, ...]) -> list[str]:
    return [f"{ROOT}/{k}" for k in keys]


def token_keys(role: Role) -> list[str]:
    out: list[str] = []
    for node in role.tokens:
        out += [f"{ROOT}/alive/{node}", f"{ROOT}/alive/{node}.$*"]
    return out


def _rule(rid: str, flow: str, messages: list[str], keys: list[str]) -> dict[str, Any]:
    return {
        "id": rid,
        "permission": "allow",
        "flows": [flow],
        "messages": messages,
        "key_exprs": keys,
    }


def role_rules(role: Role) -> list[dict[str, Any]]:
    """zenoh ACL rules for one row. Ingress: what the role's session sends to the hub; egress:
    what the hub sends to it. A publisher also learns its subscribers (egress
    declare_subscriber: zenoh filters on the writer's side), a querier its queryables."""
    n = role.name
    rules: list[dict[str, Any]] = []
    alive_all = [f"{ROOT}/alive/*"]
    if role.put:
        rules.append(_rule(f"{n}-put", "ingress", ["put"], full(role.put)))
        rules.append(_rule(f"{n}-put-learn", "egress", ["declare_subscriber"], full(role.put)))
    if role.subscribe:
        rules.append(_rule(f"{n}-sub", "ingress", ["declare_subscriber"], full(role.subscribe)))
        rules.append(_rule(f"{n}-sub-data", "egress", ["put"], full(role.subscribe)))
    if role.queryable:
        keys = full(role.queryable)
        rules.append(_rule(f"{n}-serve", "ingress", ["declare_queryable", "reply"], keys))
        rules.append(_rule(f"{n}-serve-queries", "egress", ["query"], keys))
    if role.query:
        keys = full(role.query)
        rules.append(_rule(f"{n}-query", "ingress", ["query"], keys))
        rules.append(_rule(f"{n}-query-replies", "egress", ["reply", "declare_queryable"], keys))
    if role.tokens:
        rules.append(_rule(f"{n}-token", "ingress", ["liveliness_token"], token_keys(role)))
    rules.append(
        _rule(
            f"{n}-watch",
            "ingress",
            ["declare_liveliness_subscriber", "liveliness_query"],
            alive_all,
        )
    )
    rules.append(_rule(f"{n}-watch-tokens", "egress", ["liveliness_token", "reply"], alive_all))
    return rules


def access_control(common_names: dict[str, list[str]] | None = None) -> dict[str, Any]:
    """zenoh's ``access_control`` section: default deny, each role only its row.

    common_names: role -> the certificate CNs of that role (default: just ``role``; the hub
    passes every CN of its certificate folder, so ``camera.left`` is a camera)."""
    names = {r: [r] for r in ROLES}
    for role, cns in (common_names or {}).items():
        check_role(role)
        names[role] = sorted(set(cns) | {role})
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for role in ROLES.values():
        mine = role_rules(role)
        if not mine:
            continue
        rules += mine
        subjects.append({"id": f"role-{role.name}", "cert_common_names": names[role.name]})
        policies.append(
            {
                "id": f"policy-{role.name}",
                "rules": [r["id"] for r in mine],
                "subjects": [f"role-{role.name}"],
            }
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def markdown_table() -> str:
    """The complete role table as docs/bus.md holds it (tests compare the two)."""

    def cell(keys: tuple[str, ...]) -> str:
        if not keys:
            return "—"
        return ", ".join("every key" if k == EVERY_KEY else f"`{k}`" for k in keys)

    lines = [
        "| role (certificate CN) | put | subscribe | query | queryable | liveliness tokens |",
        "|---|---|---|---|---|---|",
    ]
    for r in ROLES.values():
        tokens = ", ".join(f"`alive/{t}`" for t in r.tokens) or "—"
        lines.append(
            f"| `{r.name}` | {cell(r.put)} | {cell(r.subscribe)} | {cell(r.query)} | "
            f"{cell(r.queryable)} | {tokens} |"
        )
    return "\n".join(lines)
