"""A small progress display on stderr (a bar on a terminal, sparse lines otherwise)."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """``with Progress(total, label) as bar: ... bar.advance()``."""

    def __init__(self, total: int, label: str, enabled: bool = True, stream=None):
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.done = 0
        self.start = time.perf_counter()
        self._last_line = -1.0

    def __enter__(self) -> Progress:
        return self

    def advance(self, steps: int = 1, note: str = "") -> None:
        self.done = min(self.done + steps, self.total)
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        frac = self.done / self.total
        if self.tty:
            width = 30
            filled = int(width * frac)
            bar = "#" * filled + "-" * (width - filled)
            self.stream.write(f"\r{self.label} [{bar}] {self.done}/{self.total} "
                              f"{elapsed:5.1f}s {note[:30]:30s}")
            self.stream.flush()
        elif elapsed - self._last_line >= 5.0 or self.done == self.total:
            self._last_line = elapsed
            self.stream.write(f"{self.label}: {self.done}/{self.total} ({elapsed:.1f}s)\n")
            self.stream.flush()

    def __exit__(self, *exc) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
