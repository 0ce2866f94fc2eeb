"""The progress line: on a terminal only, one line rewritten in place, rate-limited."""

from __future__ import annotations

import io

from swarmstage.progress import Progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_writes_one_line_in_place_on_a_terminal_only():
    tty = Terminal()
    p = Progress("sim", stream=tty, period=3600.0)
    assert p.enabled
    for k in range(1000):
        p.update(0.1 * k, 2, 5, "ring")
    p.close()
    text = tty.getvalue()
    # the first update only: the next one is due an hour later
    assert text.startswith("\rsim: t 0.0 s  step 3/5 ring  x") and text.count("\r") == 1
    assert text.endswith("real time\x1b[K\n")
    p.update(1.0, 0, 5)  # closed: nothing more
    assert tty.getvalue() == text

    pipe = io.StringIO()  # not a terminal
    q = Progress("sim", stream=pipe, period=0.0)
    assert not q.enabled
    q.update(1.0, 0, 5, "circle")
    q.close()
    assert pipe.getvalue() == ""
    quiet = Progress("lab", stream=Terminal(), enabled=False, period=0.0)
    quiet.update(1.0, -1, 5)
    assert quiet.stream.getvalue() == ""


def test_progress_before_the_show_and_every_period():
    tty = Terminal()
    p = Progress("lab", stream=tty, period=0.0)
    p.update(0.0, -1, 3)
    p.update(2.0, 0, 3, "circle")
    p.close()
    parts = tty.getvalue().split("\r")[1:]
    assert parts[0].startswith("lab: t 0.0 s  no step yet  x")
    assert parts[1].startswith("lab: t 2.0 s  step 1/3 circle  x")
    assert p.updates == 2
