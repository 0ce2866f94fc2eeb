"""The lab configuration: errors name the file and the key; relative paths, defaults, the
example config; a bad codebook or calibration named before anything starts."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarmstage.cli import main
from swarmstage.config import ConfigError
from swarmstage.lab_config import load_lab
from tests.swarmstage.recordings import fleet_on_a_ring, noise_recording

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    return fleet_on_a_ring(tmp_path_factory.mktemp("labcfg") / "rec", 4)


def _lab_text(tmp_path: Path, recording: Path, **sections: str) -> Path:
    base = {
        "lab": 'show = "paper"',
        "camera": f'source = "{recording}"',
        "radio": 'port = "loop://"',
    }
    base.update(sections)
    text = "".join(f"[{name}]\n{body}\n" for name, body in base.items() if body is not None)
    path = tmp_path / "lab.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "sections, key, words",
    [
        ({"camera": "loop = true"}, "camera.source", "missing"),
        ({"radio": ""}, "radio.port", "missing"),
        ({"lab": "seed = 1"}, "lab.show", "missing"),
        ({"lab": 'show = "no_such_show"'}, "lab.show", "no such show"),
        ({"camera": 'source = "nowhere/rec"'}, "camera.source", "not found"),
        ({"camera": 'source = "camera:x"'}, "camera.source", "camera:N"),
        ({"camera": 'source = "/dev/video99"'}, "camera.source", "no such camera device"),
        ({"camera": 'source = "camera:0"\nloop = true'}, "camera.loop", "only a recording"),
        ({"lab": 'show = "paper"\nfleet = "missing.toml"'}, "lab.fleet", "file not found"),
        ({"lab": 'show = "paper"\npose_timeout = 0.05'}, "lab.pose_timeout", "control period"),
        ({"lab": 'show = "paper"\nstale_after = 0.6'}, "lab.stale_after", "<= pose_timeout"),
        ({"lab": 'show = "paper"\nstale_after = 0'}, "lab.stale_after", "> 0"),
        ({"lab": 'show = "paper"\nrobot_type = "tank"'}, "lab.robot_type", "fleet's robots"),
        ({"lab": 'show = "paper"\ncolour = 1'}, "lab.colour", "unknown key"),
        ({"monitor": "serve = 70000"}, "monitor.serve", "1..65535"),
        ({"lab": 'show = "paper"\nprocesses = ["radio"]'}, "lab.processes", "node names"),
    ],
)
def test_config_errors_name_file_and_key(recording, tmp_path, sections, key, words):
    path = _lab_text(tmp_path, recording, **sections)
    with pytest.raises(ConfigError) as e:
        load_lab(path)
    assert str(e.value).startswith(f"{path}: {key}: "), str(e.value)
    assert words in str(e.value)


def test_config_recording_of_the_wrong_size(tmp_path):
    rec = noise_recording(tmp_path / "small")
    path = _lab_text(tmp_path, rec)
    with pytest.raises(ConfigError, match=r"camera\.source: .*64x48 px, the arena's camera is "):
        load_lab(path)


def test_config_relative_paths_and_defaults(recording, tmp_path):
    (tmp_path / "rec").symlink_to(recording)
    path = _lab_text(tmp_path, recording, camera='source = "rec"\nexposure = 20')
    cfg = load_lab(path)
    assert cfg.camera_source == str(tmp_path / "rec") and not cfg.live
    assert cfg.exposure == 20.0 and cfg.radio.port == "loop://"
    assert cfg.radio.baud == 921600  # the built-in radio.toml under the override
    assert len(cfg.fleet.robots) == 10 and cfg.robot.name == "epuck"
    assert cfg.show.show.name == "paper" and cfg.keys.show == "swarmstage/arena0/show"
    assert cfg.record is None and cfg.serve is None
    assert cfg.pose_timeout == 0.5 and cfg.stale_after == 0.25  # planner.failures.STALE_AFTER


def test_example_lab_config_loads():
    cfg = load_lab(ROOT / "config" / "lab.toml")
    assert cfg.camera_source == "camera:0" and cfg.live
    assert cfg.radio.port == "/dev/ttyUSB0" and cfg.bus.listen == "tcp/127.0.0.1:7447"


def test_cli_run_config_error(recording, tmp_path, capsys):
    path = _lab_text(tmp_path, recording, lab='show = "no_such_show"')
    assert main(["run", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert f"{path}: lab.show: " in err and "no such show" in err


def test_config_bad_codebook_and_calibration_name_their_files(recording, tmp_path):
    """The tracker's checks run when the lab config loads, before any node starts."""
    fleet = tmp_path / "fleet.toml"
    text = (ROOT / "config" / "fleet.toml").read_text()
    # robot 2's code a rotation of robot 1's: the tracker could not tell them apart
    codes = [line for line in text.splitlines() if line.startswith("code = ")]
    first = codes[0].split('"')[1]
    fleet.write_text(text.replace(codes[1], f'code = "{first[1:] + first[0]}"', 1))
    path = _lab_text(tmp_path, recording, lab='show = "paper"\nfleet = "fleet.toml"')
    with pytest.raises(ConfigError) as e:
        load_lab(path)
    assert str(e.value).startswith(f"{fleet}: "), str(e.value)
    assert "cyclic Hamming distance 0" in str(e.value)
    arena = tmp_path / "arena.toml"
    # a homography that puts the arena far outside the image
    arena.write_text(
        (ROOT / "config" / "arena.toml").read_text().replace("size = [1.5, 1.5]", "size = [9, 9]")
    )
    path = _lab_text(tmp_path, recording, lab='show = "paper"\narena = "arena.toml"')
    with pytest.raises(ConfigError) as e:
        load_lab(path)
    assert str(e.value).startswith(f"{arena}: camera: "), str(e.value)
    assert "outside the 1280x1024 image" in str(e.value)
