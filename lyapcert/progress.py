"""A dependency-free progress line for long loops (training, sweeps).

Writes ``label  k/total  [elapsed, rate] postfix`` to stderr, redrawn in place at most every
``min_interval`` seconds, and a final line when closed. Disabled with ``enabled=False``.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """A progress line over ``total`` steps; :meth:`update` after each, :meth:`close` at the end
    (or use it as a context manager)."""

    def __init__(
        self,
        total: int,
        label: str = "",
        enabled: bool = True,
        stream: TextIO | None = None,
        min_interval: float = 0.25,
    ) -> None:
        self.total, self.label, self.enabled = int(total), label, enabled
        self.stream = stream if stream is not None else sys.stderr
        self.min_interval = min_interval
        self.count = 0
        self.start = time.perf_counter()
        self._last_draw = 0.0
        self.postfix = ""

    def update(self, n: int = 1, postfix: str | None = None) -> None:
        self.count += n
        if postfix is not None:
            self.postfix = postfix
        now = time.perf_counter()
        if self.enabled and (now - self._last_draw >= self.min_interval or self.count >= self.total):
            self._draw(now)
            self._last_draw = now

    def _draw(self, now: float, end: str = "") -> None:
        elapsed = now - self.start
        rate = self.count / elapsed if elapsed > 0 else 0.0
        width = 24
        filled = int(width * self.count / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        self.stream.write(
            f"\r{self.label} [{bar}] {self.count}/{self.total} [{elapsed:6.1f}s, {rate:7.1f}/s] {self.postfix}\x1b[K{end}"
        )
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self._draw(time.perf_counter(), end="\n")

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
