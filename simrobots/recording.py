"""Write recordings in the format of docs/architecture.md section 11 (read them with
``tracker.frames.RecordingSource``).

- PNG folder: ``frame_{index:06d}.png`` (8-bit grey, lossless) + ``frames.csv`` (``index,stamp``).
- JPEG folder (``jpeg_quality``): ``frame_{index:06d}.jpg`` + ``frames.csv``, as the frames of an
  MJPEG camera would be stored (a JPEG frame is re-encoded: not lossless).
- Lossless video: FFV1 in ``.mkv`` (or ``.avi``) through ``cv2.VideoWriter`` with
  ``isColor=False`` + the sidecar ``<stem>.csv`` next to it. FFV1 is lossless; the written file is
  read back and compared pixel for pixel in the tests (OpenCV 5.1 with its bundled FFmpeg decodes
  it as 3 equal BGR channels, which the reader folds back to one).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path

import cv2
import numpy as np

from simrobots.camera import SimCamera
from tracker.frames import (
    SIDECAR_NAME,
    VIDEO_SUFFIXES,
    Frame,
    FrameError,
    jpg_name,
    png_name,
    validate_frame,
)


def _stamp(x: float) -> str:
    return repr(float(x))  # shortest round-trip repr: stamps read back bit-identical


def write_recording(
    path: str | Path,
    frames: Iterable[Frame],
    *,
    video: bool = False,
    fps: float = 30.0,
    jpeg_quality: int | None = None,
) -> Path:
    """Write ``frames`` (all the same size, indices strictly increasing) as a recording.

    ``video=False``: ``path`` is a folder (created; existing frame files are overwritten) of PNG
    frames, or of JPEG frames at ``jpeg_quality`` (1..100) when it is given.
    ``video=True``: ``path`` is the video file (``.mkv`` added when it has no video suffix), FFV1
    at ``fps`` (the nominal rate in the container; the sidecar stamps are the truth). Returns the
    recording's path (folder or video file). Raises FrameError for a bad frame.
    """
    path = Path(path)
    if jpeg_quality is not None and (video or not 1 <= int(jpeg_quality) <= 100):
        raise ValueError(f"jpeg_quality must be in 1..100 for a folder, got {jpeg_quality}")
    if video and path.suffix.lower() not in VIDEO_SUFFIXES:
        path = path.with_suffix(".mkv")
    if video:
        path.parent.mkdir(parents=True, exist_ok=True)
        sidecar = path.with_suffix(".csv")
    else:
        path.mkdir(parents=True, exist_ok=True)
        sidecar = path / SIDECAR_NAME
    writer: cv2.VideoWriter | None = None
    size: tuple[int, int] | None = None
    last = -1
    rows = ["index,stamp"]
    try:
        for frame in frames:
            image = validate_frame(frame.image, *(size or (None, None)))
            if size is None:
                size = (image.shape[1], image.shape[0])
            if frame.index <= last:
                raise FrameError(f"frame index {frame.index} not greater than previous {last}")
            last = frame.index
            if video:
                if writer is None:
                    writer = cv2.VideoWriter(
                        str(path), cv2.VideoWriter_fourcc(*"FFV1"), float(fps), size, isColor=False
                    )
                    if not writer.isOpened():
                        raise FrameError(f"{path}: OpenCV cannot write FFV1 video here")
                writer.write(image)
            elif jpeg_quality is not None:
                file = path / jpg_name(frame.index)
                params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)]
                if not cv2.imwrite(str(file), image, params):
                    raise FrameError(f"{file}: cannot write JPEG")
            else:
                if not cv2.imwrite(str(path / png_name(frame.index)), image):
                    raise FrameError(f"{path / png_name(frame.index)}: cannot write PNG")
            rows.append(f"{int(frame.index)},{_stamp(frame.stamp)}")
    finally:
        if writer is not None:
            writer.release()
    sidecar.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


def render_frames(
    camera: SimCamera, poses: np.ndarray, stamps: np.ndarray, *, start_index: int = 0
) -> Iterator[Frame]:
    """Frames of ``camera`` for a trajectory: ``poses`` (T, n, 3) m, rad (NaN = absent) at
    ``stamps`` (T,) s. Frame k has index ``start_index + k``; dropped frames leave a gap."""
    poses = np.asarray(poses, dtype=np.float64)
    stamps = np.asarray(stamps, dtype=np.float64).ravel()
    if poses.ndim != 3 or poses.shape[0] != stamps.shape[0] or poses.shape[2] != 3:
        raise ValueError(f"poses must be (T, n, 3) with T = len(stamps), got {poses.shape}")
    for k in range(stamps.shape[0]):
        frame = camera.capture(poses[k], float(stamps[k]), start_index + k)
        if frame is not None:
            yield frame


def frames_equal(a: Iterable[Frame], b: Iterable[Frame]) -> bool:
    """True when two frame sequences have equal indices, stamps and pixels."""
    la, lb = list(a), list(b)
    return len(la) == len(lb) and all(
        x.index == y.index and x.stamp == y.stamp and np.array_equal(x.image, y.image)
        for x, y in zip(la, lb, strict=True)
    )
