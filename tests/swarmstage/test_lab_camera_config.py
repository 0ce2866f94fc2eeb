"""The lab config's [camera] device keys (docs/lab.md): validated on load, errors naming the
file and the key, and a key the source cannot honour refused at load."""

from __future__ import annotations

import pytest

from swarmstage.config import ConfigError
from swarmstage.lab_config import load_lab
from tests.swarmstage.recordings import noise_recording


def lab(tmp_path, camera: str):
    f = tmp_path / "lab.toml"
    f.write_text(f'[lab]\nshow = "paper"\n[camera]\n{camera}\n[radio]\nport = "/dev/null"\n')
    return f


def test_every_key_is_read(tmp_path):
    (tmp_path / "imgs").mkdir()
    cfg = load_lab(
        lab(
            tmp_path,
            'source = "pylon:0815-0000"\nexposure_us = 1500\ngain_db = 2.5\nframe_rate = 60\n'
            'pixel_format = "Mono12"\nroi = [0, 0, 1280, 1024]\ntrigger = "line1"\n'
            'stamps = "camera"\nemulator_images = "imgs"\n',
        )
    )
    c = cfg.camera
    assert cfg.camera_source == "pylon:0815-0000" and not cfg.live  # it plays images
    assert (c.exposure_us, c.gain_db, c.frame_rate) == (1500.0, 2.5, 60.0)
    assert (c.pixel_format, c.roi, c.trigger, c.stamps) == ("Mono12", (0, 0, 1280, 1024),
                                                            "line1", "camera")  # fmt: skip
    assert c.emulator_images == str(tmp_path / "imgs")
    real = load_lab(lab(tmp_path, 'source = "pylon:1"\nexposure_us = 800\n'))
    assert real.live and real.camera.exposure_us == 800.0


@pytest.mark.parametrize(
    ("camera", "message"),
    [
        ('source = "pylon:0"\nexposure_us = -5', "camera.exposure_us: must be > 0"),
        ('source = "pylon:0"\ngain_db = -1', "camera.gain_db: must be >= 0"),
        ('source = "pylon:0"\npixel_format = "Mono10"', "pixel_format: must be one of 'Mono8'"),
        ('source = "pylon:0"\ntrigger = "line2"', "camera.trigger: must be one of 'free', 'line1'"),
        ('source = "pylon:0"\nstamps = "gps"', "camera.stamps: must be one of 'camera', 'host'"),
        ('source = "pylon:0"\nroi = [0, 0, 100]', "camera.roi: must be [x, y, w, h]"),
        ('source = "pylon:0"\nroi = [0, 0, 0, 10]', "camera.roi[2]: must be >= 1"),
        ('source = "pylon:0"\nemulator_images = "nope"', "camera.emulator_images:"),
        ('source = "pylon:0"\nshutter_us = 5', "camera.shutter_us: unknown key"),
        ('source = "pylon:"', "camera.source: 'pylon:': expected pylon:N"),
        ('source = "pylon:0"\nexposure = 5', "camera.exposure: pylon:0: exposure (backend"),
        ('source = "camera:0"\ngain_db = 1', "camera.gain_db: camera:0: camera setting gain_db"),
        ('source = "camera:0"\nstamps = "camera"', "a OpenCV (UVC) source can only do 'host'"),
    ],
)
def test_bad_keys_are_clear_errors(tmp_path, camera, message):
    with pytest.raises(ConfigError) as e:
        load_lab(lab(tmp_path, camera))
    assert str(e.value).startswith(str(tmp_path / "lab.toml"))
    assert message in str(e.value)


def test_a_recording_honours_no_device_key(tmp_path):
    rec = noise_recording(tmp_path / "rec", size=(1280, 1024), n=2)
    with pytest.raises(ConfigError, match=r"camera\.frame_rate: .*a recording source cannot"):
        load_lab(lab(tmp_path, f'source = "{rec}"\nframe_rate = 30'))
