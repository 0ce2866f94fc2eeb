"""Bus security (docs/bus.md "Security"): the lab CA and the
role certificates (:mod:`swarmstage.security.certs`), the role table and the zenoh
access-control policy generated from it (:mod:`swarmstage.security.roles`)."""
