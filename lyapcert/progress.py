"""A dependency-free progress line for long loops (training, sweeps).

On a terminal, writes ``label [bar] k/total [elapsed, rate] postfix`` to stderr, redrawn in
place at most every ``min_interval`` seconds, and a final line when closed. On anything else
(a file, a pipe, a CI log: ``stream.isatty()`` is false) it writes plain newline-terminated
lines instead, ``label k/total (pct%) [elapsed, rate] postfix``: one when ``plain_interval``
seconds have passed or a tenth of ``total`` was done since the last one, and a final one when
closed, so a log gets a dozen readable lines rather than hundreds of ``\\r`` redraws on one.
Disabled with ``enabled=False``.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _is_terminal(stream: TextIO) -> bool:
    """Whether ``stream`` is an interactive terminal (``False`` when it cannot say)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class Progress:
    """A progress line over ``total`` steps; :meth:`update` after each, :meth:`close` at the end
    (or use it as a context manager).

    ``initial``: steps already done before this run (a resumed sweep's finished cells): counted
    in ``k``, not in the rate. ``plain``: plain lines (``True``) or an in-place line (``False``); ``None`` (the default)
    chooses plain lines unless ``stream`` is a terminal. Leaving the context on an exception
    (Ctrl-C) ends an in-place line with a newline and adds no plain line, so the caller's
    message follows on a line of its own.
    """

    #: Plain mode: a line after this share of ``total`` even before ``plain_interval``.
    PLAIN_FRACTION = 0.1

    def __init__(
        self,
        total: int,
        label: str = "",
        enabled: bool = True,
        stream: TextIO | None = None,
        min_interval: float = 0.25,
        plain: bool | None = None,
        plain_interval: float = 10.0,
        initial: int = 0,
    ) -> None:
        self.total, self.label, self.enabled = int(total), label, enabled
        self.stream = stream if stream is not None else sys.stderr
        self.min_interval = min_interval
        self.plain = not _is_terminal(self.stream) if plain is None else bool(plain)
        self.plain_interval = plain_interval
        self.count = self.initial = int(initial)
        self.start = time.perf_counter()
        self._last_draw = 0.0
        self._last_line = (self.start, self.count)  # plain mode: (time, count) of the last line
        self.postfix = ""

    def update(self, n: int = 1, postfix: str | None = None) -> None:
        """Count ``n`` more steps (and show ``postfix`` from now on); redraw when it is time."""
        self.count += n
        if postfix is not None:
            self.postfix = postfix
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.plain:
            if self._plain_line_due(now):
                self._write_line(now)
        elif now - self._last_draw >= self.min_interval or self.count >= self.total:
            self._draw(now)
            self._last_draw = now

    def _plain_line_due(self, now: float) -> bool:
        """Plain mode: a line is due once ``plain_interval`` seconds or a tenth of ``total`` have
        passed since the last one; never at the end, which :meth:`close` writes."""
        last_time, last_count = self._last_line
        if self.count >= self.total:
            return False
        return now - last_time >= self.plain_interval or self.count - last_count >= self.PLAIN_FRACTION * self.total

    def _timing(self, now: float, padded: bool) -> str:
        """``[elapsed, rate]``, fixed-width when ``padded`` (the in-place line)."""
        elapsed = now - self.start
        rate = (self.count - self.initial) / elapsed if elapsed > 0 else 0.0
        return f"[{elapsed:6.1f}s, {rate:7.1f}/s]" if padded else f"[{elapsed:.1f}s, {rate:.2f}/s]"

    def _write_line(self, now: float) -> None:
        """Plain mode: one newline-terminated line, no control characters."""
        share = 100.0 * self.count / self.total if self.total > 0 else 100.0
        parts = (
            self.label,
            f"{self.count}/{self.total}",
            f"({share:.0f}%)",
            self._timing(now, padded=False),
            self.postfix,
        )
        self.stream.write(" ".join(p for p in parts if p) + "\n")
        self.stream.flush()
        self._last_line = (now, self.count)

    def _draw(self, now: float, end: str = "") -> None:
        """Terminal mode: redraw the line in place (carriage return, erase to end of line)."""
        width = 24
        filled = int(width * self.count / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        self.stream.write(
            f"\r{self.label} [{bar}] {self.count}/{self.total} {self._timing(now, padded=True)} "
            f"{self.postfix}\x1b[K{end}"
        )
        self.stream.flush()

    def close(self) -> None:
        """Write the final line."""
        if not self.enabled:
            return
        if self.plain:
            self._write_line(time.perf_counter())
        else:
            self._draw(time.perf_counter(), end="\n")

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        if exc_type is None or not self.plain:
            self.close()
