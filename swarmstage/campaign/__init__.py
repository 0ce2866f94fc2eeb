"""Campaigns: many randomized episodes on a local pool or a Dask cluster
(``swarmstage campaign``; docs/testing.md "Campaigns"). ``spec``: the spec file; ``episodes``:
episode k drawn from (spec, seed, k) and run in a process of its own; ``pool``: the local
pool; ``dask``: the cluster; ``log``, ``summary``, ``plot``: what a campaign writes."""
