"""`swarmstage campaign`'s contract (swarmstage.campaign, docs/testing.md "Campaigns"): the log's
keys, `--only` reruns exactly, `--resume`, an episode that crashes and one that hangs are
reported while the rest goes on, a bad spec is a clear error. Ideal loop, 4-6 robots: each
episode is a few seconds in a process of its own."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest

from swarmstage.campaign.episodes import FAULT_ENV, draw
from swarmstage.campaign.log import KEYS, LogWriter, read_log
from swarmstage.campaign.spec import PLACES, load_spec
from swarmstage.campaign.summary import CampaignProgress, rerun_command
from swarmstage.cli import main
from swarmstage.config import ConfigError

TINY = """
name = "tiny"
loop = "ideal"
camera = "ideal"
robots = [4, 6]
timeout = {timeout}
[[family]]
transition = "disk-to-ring"
[[family]]
transition = "bar-to-crossing-bar"
[perturb]
probability = 1.0
fraction = [0.2, 0.6]
place = {{ anywhere = 1, beside-robot = 1 }}
"""
# what must be equal between two runs of one episode (the ideal loop is deterministic)
FIGURES = ("k", "seed", "show", "n", "events", "verdict", "reason", "contacts")
FIGURES += ("min_separation", "ratios", "times", "applied", "sim_s")


def tiny_spec(tmp_path: Path, timeout: float = 300.0) -> str:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY.format(timeout=timeout))
    return str(path)


def by_k(path: Path) -> dict[int, dict]:
    records, broken = read_log(path)
    assert broken == 0
    ks = [r["k"] for r in records]
    assert len(ks) == len(set(ks)), ks  # every episode once
    return {r["k"]: r for r in records}


def test_log_keys_figures_and_only_reruns_exactly(tmp_path, capsys):
    spec = tiny_spec(tmp_path)
    log, plot = tmp_path / "c.jsonl", tmp_path / "c.png"
    args = ["campaign", spec, "--episodes", "3", "--seed", "5", "--jobs", "2", "--quiet"]
    assert main([*args, "--log", str(log), "--plot", str(plot)]) == 0
    out = capsys.readouterr().out
    first = by_k(log)
    assert sorted(first) == [0, 1, 2]
    for k, r in first.items():
        assert set(KEYS) <= set(r), set(KEYS) - set(r)
        assert r["verdict"] == "ok", r
        assert r["contacts"] == 0 and r["reason"] == ""
        assert 0 < r["min_separation"] < 1.0  # m
        assert len(r["ratios"]) == 2 and all(x >= 1.0 for x in r["ratios"])
        assert r["worker"]["host"] and r["worker"]["pid"] > 0 and r["worker"]["via"] == "local"
        assert r["wall_s"] > 0
        assert r["events"] == draw(load_spec(spec), 5, k)["events"]
        # the pick-up happened in the second step (timed from its start)
        assert [a["kind"] for a in r["applied"]] == ["perturb"]
        assert 4 <= r["n"] <= 6
    assert "all" in out and "closest episodes:" in out
    assert plot.stat().st_size > 10_000 and plot.read_bytes()[:4] == b"\x89PNG"
    # --only reruns exactly that episode: the same figures
    again = tmp_path / "only.jsonl"
    assert main([*args, "--only", "2", "--log", str(again)]) == 0
    rerun = by_k(again)
    assert sorted(rerun) == [2]
    assert {f: rerun[2][f] for f in FIGURES} == {f: first[2][f] for f in FIGURES}
    assert rerun[2]["worker"]["pid"] != first[2]["worker"]["pid"]  # a process of its own
    assert rerun_command(spec, 5, 2) in out  # 3 episodes: all 3 listed, closest first


def test_resume_runs_only_what_the_log_lacks(tmp_path, capsys):
    spec = tiny_spec(tmp_path)
    log = tmp_path / "r.jsonl"
    base = ["campaign", spec, "--seed", "7", "--jobs", "2", "--quiet", "--log", str(log)]
    assert main([*base, "--episodes", "2"]) == 0
    first = by_k(log)
    assert main([*base, "--episodes", "3", "--resume"]) == 0
    second = by_k(log)
    assert sorted(second) == [0, 1, 2]
    # the first two lines untouched (not rerun: the same worker pid)
    assert [second[k]["worker"] for k in (0, 1)] == [first[k]["worker"] for k in (0, 1)]
    err = capsys.readouterr().err
    assert "3 episodes, 2 in the log, 1 to run" in err
    # --report: the log's summary, nothing run
    assert main(["campaign", spec, "--seed", "7", "--log", str(log), "--report"]) == 0
    out = capsys.readouterr().out
    assert "3 episodes: contacts 0 (in 0 episodes), stuck 0" in out
    assert len(read_log(log)[0]) == 3
    # a log that has episodes needs --resume; one of another campaign is refused
    assert main([*base, "--episodes", "3"]) == 2
    assert "already holds 3 episodes" in capsys.readouterr().err
    other = ["campaign", spec, "--seed", "8", "--quiet", "--log", str(log), "--resume"]
    assert main(other) == 2
    assert "another campaign" in capsys.readouterr().err
    # a line cut short by a kill is skipped and the next record starts a line of its own
    with log.open("a") as f:
        f.write('{"k": 9, "se')
    w = LogWriter(log)
    w.write({"k": 10, "verdict": "ok"})
    w.close()
    records, broken = read_log(log)
    assert broken == 1 and sorted(r["k"] for r in records) == [0, 1, 2, 10]


def test_a_crash_and_a_hang_are_error_episodes_and_the_rest_goes_on(tmp_path, monkeypatch, capsys):
    spec = tiny_spec(tmp_path, timeout=40.0)
    log = tmp_path / "f.jsonl"
    monkeypatch.setenv(FAULT_ENV, "1:crash,2:hang")
    code = main(["campaign", spec, "--episodes", "4", "--jobs", "2", "--quiet", "--log", str(log)])
    assert code == 1  # failed episodes: exit status 1, the campaign itself ran to its end
    r = by_k(log)
    assert sorted(r) == [0, 1, 2, 3]
    assert r[0]["verdict"] == "ok" and r[3]["verdict"] == "ok"
    assert r[1]["verdict"] == "error"
    assert r[1]["reason"] == "crashed: killed by SIGSEGV"
    assert "Segmentation fault" in r[1]["stderr"] and "drill: crashing" in r[1]["stderr"]
    assert r[2]["verdict"] == "error"
    assert r[2]["reason"] == "hung: no result within 40 s (killed)"
    assert "drill: hanging" in r[2]["stderr"]
    assert 40.0 <= r[2]["wall_s"] < 60.0
    for k in (1, 2):  # the log line's keys even without figures
        assert set(KEYS) <= set(r[k]) and r[k]["contacts"] is None
    out = capsys.readouterr().out
    assert "worst episodes:" in out
    assert rerun_command(spec, 0, 1) in out and rerun_command(spec, 0, 2) in out


@pytest.mark.parametrize(
    "edit, message",
    [
        ("robots = [4, 6]", None),  # the spec as written loads
        ("robots = [6, 4]", "robots: need lo <= hi, got [6, 4]"),
        ('loop = "ideal"', None),
        ('loop = "fast"', "loop: must be one of full, ideal, got 'fast'"),
        ("timeout = 300.0", None),
        ("timeout = -1.0", "timeout: must be > 0, got -1.0"),
    ],
)
def test_spec_values_are_checked(tmp_path, edit, message):
    text = TINY.format(timeout=300.0)
    key = edit.split(" = ")[0]
    lines = [edit if line.startswith(f"{key} = ") else line for line in text.splitlines()]
    path = tmp_path / "s.toml"
    path.write_text("\n".join(lines))
    if message is None:
        load_spec(path)
        return
    with pytest.raises(ConfigError) as e:
        load_spec(path)
    assert str(e.value) == f"{path}: {message}"


@pytest.mark.parametrize(
    "text, message",
    [
        ('name = "x"', "family: missing"),
        ('name = "x"\n[[family]]\nshow = "nope"', "family[0].show: no built-in show 'nope'"),
        ('name = "x"\n[[family]]\ntransition = "spiral"', "family[0].transition: must be one of"),
        (
            'name = "x"\n[[family]]\ntransition = "disk-to-ring"\nshow = "paper"',
            "family[0]: needs exactly one of `transition`, `show` or `random = true`",
        ),
        (
            'name = "x"\n[[family]]\nrandom = true\n[perturb]\nprobability = 1.5',
            "perturb.probability: a probability must be in [0, 1], got 1.5",
        ),
        (
            'name = "x"\n[[family]]\nrandom = true\n[perturb]\nplace = { on-top = 1.0 }',
            "perturb.place.on-top: unknown key (allowed: anywhere, beside-reflection, "
            "beside-robot)",
        ),
        (
            'name = "x"\n[[family]]\nrandom = true\n[perturb]\nfraction = [0.2, 1.5]',
            "perturb.fraction: need 0 < lo <= hi <= 1, got [0.2, 1.5]",
        ),
        ('name = "x"\nrobot = [4, 6]\n[[family]]\nrandom = true', "robot: unknown key"),
        ('name = "x"\n[[family]]\nshow = "missing.toml"', "family[0].show: show file"),
    ],
)
def test_a_bad_spec_is_a_clear_error(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text + "\n")
    with pytest.raises(ConfigError) as e:
        load_spec(path)
    assert str(e.value).startswith(f"{path}: {message}"), str(e.value)


def test_a_bad_spec_exits_2_naming_it(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('name = "x"\n[[family]]\ntransition = "disk-to-ring"\nweight = 0\n')
    assert main(["campaign", str(path), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert f"swarmstage campaign: error: {path}: family[0].weight: must be > 0, got 0.0" in err
    assert main(["campaign", "no-such-spec", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "no such campaign spec (built-in: default, ideal-random, quick" in err


def test_the_draw_is_a_pure_function_of_spec_seed_and_k():
    spec = load_spec("default")
    assert draw(spec, 3, 17) == draw(spec, 3, 17)
    assert draw(spec, 3, 17) != draw(spec, 3, 18) and draw(spec, 3, 17) != draw(spec, 4, 17)
    eps = [draw(spec, 0, k) for k in range(400)]
    fams = {e["family"] for e in eps}
    assert fams == {"bar-to-crossing-bar", "ring-to-small-disk", "disk-to-ring", "paper"}
    for e in eps:
        lo, hi = (6, 16) if e["family"] == "paper" else (6, 24)
        assert lo <= e["n"] <= hi
    perturbs = [x for e in eps for x in e["events"] if x["kind"] == "perturb"]
    # probability 0.8: 320 of 400 expected (binomial sd 8)
    assert 290 <= len(perturbs) <= 350
    assert all(0.2 <= p["fraction"] <= 0.6 and 0.5 <= p["after"] <= 2.5 for p in perturbs)
    places = {p: sum(x["place"] == p for x in perturbs) for p in PLACES}
    assert all(70 <= c <= 150 for c in places.values()), places  # 1/3 each
    kinds = [x["kind"] for e in eps for x in e["events"]]
    for kind in ("fail", "intruder", "obstacles"):  # probability 0.1 each: 40 of 400
        assert 20 <= kinds.count(kind) <= 62, (kind, kinds.count(kind))
    fails = [x for e in eps for x in e["events"] if x["kind"] == "fail"]
    assert all(1 <= len(f["robots"]) <= 2 for f in fails)
    # the draw does not depend on the episode count: episode k is k in any campaign
    assert np.all([draw(spec, 0, k) == eps[k] for k in (0, 99, 399)])


def test_progress_line_writes_its_final_state_on_close():
    stream = io.StringIO()
    p = CampaignProgress(3, stream=stream, enabled=True, period=3600.0)
    for verdict in ("ok", "fail", "error"):
        p.episode(verdict)
    p.close()
    text = stream.getvalue()
    assert text.startswith("\rcampaign: 1/3 episodes  0 failed  ")  # the first, then not again
    last = text.rsplit("\r", 1)[1]
    assert last.startswith("campaign: 3/3 episodes  2 failed  ") and last.endswith("\x1b[K\n")
    quiet = io.StringIO()
    q = CampaignProgress(3, stream=quiet)  # not a terminal: nothing
    q.episode("ok")
    q.close()
    assert quiet.getvalue() == ""


def test_builtin_specs_load():
    for name in ("default", "quick", "ideal-random"):
        spec = load_spec(name)
        assert spec.name == name and len(spec.digest) == 12
    assert load_spec("default").with_overrides(loop="ideal").loop == "ideal"
    assert load_spec("default").digest != load_spec("default").with_overrides(loop="ideal").digest
    line = json.dumps(draw(load_spec("default"), 0, 0))  # an episode is plain JSON
    assert json.loads(line)["spec"] == "default"


def test_the_verdict_follows_the_runs_summary(epuck):
    """`fail` for robots out of the pattern (a per-step `out_of_pattern` field, as issue 17's
    summary gives it) and for a run that says it did not complete; `ok` otherwise. On a real
    ideal-loop run's summary, with those fields set."""
    from swarmstage.campaign.episodes import build_show, figures, sim_options
    from swarmstage.ideal_loop import run_ideal

    ep = draw(load_spec("ideal-random"), 0, 3)
    ep["n"] = 5
    ep["kind"], ep["source"], ep["family"] = "transition", "disk-to-ring", "disk-to-ring"
    show = build_show(ep, epuck)
    result = run_ideal(epuck, show, 5, sim_options(ep, show))
    assert figures(ep, result, show)["verdict"] == "ok"
    summary = result.summary()

    def with_(step_field: dict, completed: bool = True):
        s = {**summary, "completed": completed}
        s["transitions"] = [{**t, **step_field} for t in summary["transitions"]]
        result.summary = lambda: s
        return figures(ep, result, show)

    r = with_({"out_of_pattern": 0})
    assert r["verdict"] == "ok" and r["out_of_pattern"] == [0, 0]
    r = with_({"out_of_pattern": 2})
    assert (r["verdict"], r["reason"], r["out_of_pattern"]) == (
        "fail",
        "robots out of the pattern",
        [2, 2],
    )
    r = with_({"robots_out_of_pattern": [4]})
    assert r["reason"] == "robots out of the pattern" and r["out_of_pattern"] == [1, 1]
    r = with_({}, completed=False)
    assert (r["verdict"], r["reason"]) == ("fail", "not completed")


def test_a_show_file_family_and_a_show_too_small_for_its_robots_refused(tmp_path):
    """A show file (relative to the spec's folder) is a family; an episode whose show cannot
    hold its robots is `refused`, naming the step and how many fit."""
    from swarmstage.campaign.episodes import run_episode

    (tmp_path / "shows").mkdir()
    (tmp_path / "shows" / "dot.toml").write_text(
        'name = "dot"\nrobots = 20\nbands = false\n[[step]]\nname = "dot"\n'
        '[[step.pattern]]\nshape = "disk"\ncenter = [0.0, 0.0]\nradius = 0.12\n'
        "color = [255, 255, 255]\n"
    )
    spec = tmp_path / "s.toml"
    spec.write_text(
        'name = "s"\nloop = "ideal"\nrobots = [20, 20]\n[[family]]\nshow = "shows/dot.toml"\n'
    )
    loaded = load_spec(spec)
    assert loaded.families[0].source == str((tmp_path / "shows" / "dot.toml").resolve())
    assert loaded.families[0].name == "dot"
    record = run_episode(draw(loaded, 0, 0))
    assert record["verdict"] == "refused"
    assert "step[0].pattern[0]: 20 robots" in record["reason"], record["reason"]
    assert record["contacts"] is None and set(KEYS) - {"wall_s", "worker"} <= set(record)
