"""The README's outside-client example, unchanged, in its own process, against a running
`swarmstage sim --realtime` on the default endpoint: it decodes the fleet's poses."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MARKER = "<!-- outside-client -->"


def readme_example() -> str:
    """The first ```python block after the MARKER line of README.md."""
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    start = lines.index(MARKER)
    begin = next(i for i in range(start + 1, len(lines)) if lines[i].strip() == "```python")
    end = next(i for i in range(begin + 1, len(lines)) if lines[i].strip() == "```")
    return "\n".join(lines[begin + 1 : end]) + "\n"


def _listening(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


def test_readme_client_decodes_the_poses_of_a_realtime_sim(default_endpoint, tmp_path):
    script = tmp_path / "client.py"
    script.write_text(readme_example())
    port = int(default_endpoint.rsplit(":", 1)[1])
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CI": "1"}
    # no --endpoint: the sim listens on config/bus.toml's bus.listen, where the README looks
    sim = subprocess.Popen(
        [sys.executable, "-m", "swarmstage", "sim", "--realtime", "--robots", "4"]
        + ["--duration", "300", "--quiet"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    client = None
    try:
        deadline = time.monotonic() + 120
        while not _listening(port):
            assert sim.poll() is None, sim.stderr.read()
            assert time.monotonic() < deadline, "the sim never listened on the default endpoint"
            time.sleep(0.1)
        client = subprocess.Popen(
            [sys.executable, str(script)],
            cwd=tmp_path,  # nothing of swarmstage on its path: zenoh, struct, numpy only
            env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        rows: list[list[str]] = []

        def read() -> None:
            for line in client.stdout:
                rows.append(line.split())
                if len(rows) >= 80:
                    return

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        reader.join(300)  # the nodes start, the tracker locks the IDs: a while on a busy machine
    finally:
        if client is not None:
            client.kill()
            client.wait()
        sim.terminate()
        sim.wait(30)
    assert len(rows) >= 80, (client.stderr.read() if client else "", rows)
    ids = {int(r[1]) for r in rows}
    assert ids <= {1, 2, 3, 4} and len(ids) >= 3, ids
    frames = [int(r[0]) for r in rows]
    assert frames == sorted(frames)  # one sample after the other, in frame order
    xy = [(float(r[2]), float(r[3])) for r in rows]
    # the paper show's 1.5 m arena for 4 robots, centred on the origin
    assert all(abs(x) <= 0.75 and abs(y) <= 0.75 for x, y in xy), xy
    assert all(-3.1416 <= float(r[4]) <= 3.1416 for r in rows)
