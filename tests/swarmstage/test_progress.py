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
    # the first update, then the next is due an hour later: close() writes the last state
    assert text.startswith("\rsim: t 0.0 s  step 3/5 ring  x") and text.count("\r") == 2
    assert text.split("\r")[2].startswith("sim: t 99.9 s  step 3/5 ring  x")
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


def test_progress_close_writes_the_final_state_of_a_short_run():
    """A run that ends before the second update is due (a 1-s ideal run) still ends on its
    final state, not on its first."""
    tty = Terminal()
    p = Progress("sim", stream=tty, period=3600.0)
    p.update(0.1, 0, 5, "circle")
    p.update(61.3, 4, 5, "stars")
    p.close()
    parts = tty.getvalue().split("\r")[1:]
    assert len(parts) == 2 and p.updates == 2
    assert parts[0].startswith("sim: t 0.1 s  step 1/5 circle  x")
    assert parts[1].startswith("sim: t 61.3 s  step 5/5 stars  x") and parts[1].endswith("\n")
    up_to_date = Progress("sim", stream=Terminal(), period=0.0)
    up_to_date.update(1.0, 0, 5, "circle")
    up_to_date.close()  # nothing pending: the line is not written twice
    assert up_to_date.updates == 1 and up_to_date.stream.getvalue().count("\r") == 1
