"""A small progress display on stderr (a bar on a terminal, sparse lines otherwise)."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress", "StageProgress"]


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


class StageProgress:
    """Which stages of a build run, on one line: ``build: derive 12/46 g2_5 | compile 3/4
    u_1a2b | 8.1s``. ``stage(name, detail)`` is called (from any thread) as a step starts:
    ``derive`` / ``refit`` per path (``paths`` of them), ``generate``, ``compile`` and
    ``compiled`` per unit compiled ahead, ``final`` per unit of the final build, ``link``
    and ``linked``. On a terminal the line is redrawn in
    place; otherwise a line is written when a stage starts and at most every 5 s."""

    ORDER = ("derive", "refit", "generate", "compile", "link")

    def __init__(self, label: str, paths: int, enabled: bool = True, stream=None):
        import threading

        self.label, self.paths = label, max(int(paths), 1)
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.perf_counter()
        self.counts = dict.fromkeys(self.ORDER, 0)
        self.detail = dict.fromkeys(self.ORDER, "")
        self.running: set[str] = set()
        self.compiling: list[str] = []  # units being compiled ahead, oldest first
        self.seen: list[str] = []
        self._lock = threading.Lock()
        self._last_line = -1.0

    def __enter__(self) -> StageProgress:
        return self

    def stage(self, name: str, detail: str = "") -> None:
        with self._lock:
            if name in ("derive", "refit"):
                self.counts[name] += 1
                self.running.add(name)
                if name == "refit":
                    self.running.discard("derive")
            elif name == "compile":
                self.compiling.append(detail)
                self.running.add(name)
                detail = self.compiling[0]
            elif name == "final":  # the final build's units (registry, leftovers)
                self.running.add("compile")
                name = "compile"
                detail = self.compiling[0] if self.compiling else detail
            elif name == "compiled":
                if detail in self.compiling:
                    self.compiling.remove(detail)
                self.counts["compile"] += 1
                if not self.compiling:
                    self.running.discard("compile")
                name = "compile"
                detail = self.compiling[0] if self.compiling else detail
            elif name in ("generate", "link"):
                self.running -= {"derive", "refit", "generate"}
                self.running.add(name)
            elif name == "linked":
                self.running.clear()
                name = "link"
            if name not in self.detail:
                return
            self.detail[name] = detail
            new = name not in self.seen
            if new:
                self.seen.append(name)
            self._show(new)

    def _text(self) -> str:
        parts = []
        for name in self.ORDER:
            if name not in self.running:
                continue
            count = self.counts[name]
            if name in ("derive", "refit"):
                parts.append(f"{name} {count}/{self.paths} {self.detail[name]}")
            elif name == "compile":
                parts.append(f"compile {count} done, {len(self.compiling)} running "
                             f"{self.detail[name][:24]}")
            else:
                parts.append(name)
        return " | ".join(parts) or "done"

    def _show(self, new: bool) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        text = f"{self.label}: {self._text()} ({elapsed:.1f}s)"
        if self.tty:
            self.stream.write(f"\r{text[:100]:100s}")
            self.stream.flush()
        elif new or elapsed - self._last_line >= 5.0:
            self._last_line = elapsed
            self.stream.write(text + "\n")
            self.stream.flush()

    def __exit__(self, *exc) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
