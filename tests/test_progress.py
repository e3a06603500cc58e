"""Issue #15: :class:`lyapcert.progress.Progress` on a stream that is not a terminal (a log
file, a pipe, CI) writes a bounded number of plain newline-terminated lines, and on a terminal
still redraws one line in place."""

from __future__ import annotations

import io

import pytest

from lyapcert import progress as progress_module
from lyapcert.progress import Progress


class Terminal(io.StringIO):
    """A captured stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def assert_plain(text: str) -> list[str]:
    """``text`` is newline-terminated lines without carriage returns or escape sequences."""
    assert "\r" not in text and "\x1b" not in text, repr(text[:200])
    assert text.endswith("\n"), repr(text[-200:])
    lines = text.splitlines()
    assert all(line.strip() for line in lines), lines
    return lines


def test_a_non_terminal_gets_a_plain_line_per_tenth_and_a_final_line():
    stream = io.StringIO()
    with Progress(1000, label="fit", stream=stream) as bar:
        for i in range(1000):
            bar.update(1, postfix=f"loss {1 / (i + 1):.4g}")
    lines = assert_plain(stream.getvalue())
    assert 2 <= len(lines) <= 11, lines  # at most one per 10 % (9 before the end) and the final one
    assert lines[0].startswith("fit 100/1000 (10%) [")
    assert lines[-1].startswith("fit 1000/1000 (100%) [") and lines[-1].endswith("loss 0.001")


def test_a_slow_loop_gets_a_plain_line_per_interval(monkeypatch):
    clock = iter(range(0, 10_000, 4))  # every call to perf_counter: 4 s later
    monkeypatch.setattr(progress_module.time, "perf_counter", lambda: float(next(clock)))
    stream = io.StringIO()
    with Progress(10_000, label="bench", stream=stream, plain_interval=10.0) as bar:
        for _ in range(25):  # 100 s, 0.25 % of the total
            bar.update(1)
    lines = assert_plain(stream.getvalue())
    assert 9 <= len(lines) <= 11, lines  # one per 10 s and the final one


def test_an_interrupted_plain_progress_adds_no_final_line():
    stream = io.StringIO()
    with pytest.raises(KeyboardInterrupt):
        with Progress(100, label="bench", stream=stream) as bar:
            bar.update(50)
            raise KeyboardInterrupt
    lines = assert_plain(stream.getvalue())
    assert lines == [lines[0]] and lines[0].startswith("bench 50/100 (50%)")


def test_a_terminal_still_gets_one_line_redrawn_in_place():
    stream = Terminal()
    with Progress(100, label="fit", stream=stream, min_interval=0.0) as bar:
        for _ in range(100):
            bar.update(1)
    text = stream.getvalue()
    assert text.count("\r") == 101 and text.count("\n") == 1 and text.endswith("\x1b[K\n")


def test_a_resumed_count_is_not_in_the_rate():
    stream = io.StringIO()
    with Progress(10, label="bench", stream=stream, initial=8):
        pass
    (line,) = assert_plain(stream.getvalue())
    assert line.startswith("bench 8/10 (80%) [") and ", 0.00/s]" in line


def test_disabled_writes_nothing():
    stream = io.StringIO()
    with Progress(10, stream=stream, enabled=False) as bar:
        bar.update(10)
    assert stream.getvalue() == ""
