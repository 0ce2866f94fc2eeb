"""The kernel warm-up: whether numba's cache is filled, and the one line said before a run
that has to compile."""

from __future__ import annotations

import io

import swarmstage.warm as warm
from swarmstage.warm import _KERNEL_MODULES, kernels_cached, say_if_compiling, start_timeout


def test_an_empty_cache_folder_says_compiling_a_filled_one_says_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(warm, "_said", False)
    assert not kernels_cached()
    assert start_timeout() == 600.0  # a node compiling on a loaded machine is given time
    said = io.StringIO()
    say_if_compiling(said)
    say_if_compiling(said)  # once a process
    assert said.getvalue() == "swarmstage: compiling kernels (first run only, up to a minute)\n"
    # numba's layout under NUMBA_CACHE_DIR: a folder per source folder, an index per function
    for k, module in enumerate(_KERNEL_MODULES):
        stem = module.rsplit("/", 1)[1].removesuffix(".py")
        folder = tmp_path / f"src{k}"
        folder.mkdir()
        if k < len(_KERNEL_MODULES) - 1:
            (folder / f"{stem}.kernel-12.py311.nbi").write_bytes(b"")
    assert not kernels_cached()  # one package's kernels still missing
    last = _KERNEL_MODULES[-1].rsplit("/", 1)[1].removesuffix(".py")
    (tmp_path / f"src{len(_KERNEL_MODULES) - 1}" / f"{last}.kernel-3.py311.nbi").write_bytes(b"")
    assert kernels_cached() and start_timeout() == 60.0
    monkeypatch.setattr(warm, "_said", False)
    quiet = io.StringIO()
    say_if_compiling(quiet)
    assert quiet.getvalue() == ""
