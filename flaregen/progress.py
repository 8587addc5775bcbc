"""Progress displays through ``tqdm.auto``: a widget in Jupyter, a bar on a terminal, sparse
redraws otherwise; work shorter than :data:`DELAY` seconds shows nothing."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress", "StageProgress"]


DELAY = 2.0  # seconds of work before a bar shows: short work shows none


def _tqdm(label: str, total, stream, bar_format, initial: int):
    """A ``tqdm.auto`` bar (a widget in Jupyter, a line on a terminal), shown now; off a
    terminal it redraws at most every 5 s."""
    from tqdm.auto import tqdm

    tty = hasattr(stream, "isatty") and stream.isatty()
    return tqdm(total=total, desc=label, file=stream, initial=initial,
                mininterval=0.1 if tty else 5.0, bar_format=bar_format, dynamic_ncols=True)


class _Bar:
    """The part of a ``tqdm`` bar that :class:`Progress` and :class:`StageProgress` use, made
    a real bar (:func:`_tqdm`) at the first update ``delay`` seconds or more after the start,
    as ``tqdm(delay=...)`` would first show it: work shorter than that neither shows nor
    imports ``tqdm`` (0.1 s of imports, a tenth of a warm render's fixed cost)."""

    def __init__(self, label: str, total, enabled: bool, stream, delay: float,
                 bar_format=None):
        self.label, self.enabled, self.delay = label, enabled, delay
        self.stream, self.bar_format = stream or sys.stderr, bar_format
        self.start = time.perf_counter()
        self._total, self.n, self.shown = total, 0, None
        self._text: dict[str, tuple[str, bool]] = {}

    @property
    def total(self):
        return self._total

    @total.setter
    def total(self, value) -> None:
        self._total = value
        if self.shown is not None:
            self.shown.total = value

    def _live(self):
        """The real bar, made once the delay has passed (None before, or when disabled)."""
        if (self.shown is None and self.enabled
                and time.perf_counter() - self.start >= self.delay):
            self.shown = _tqdm(self.label, self._total, self.stream, self.bar_format, self.n)
            for method, (text, _) in self._text.items():
                getattr(self.shown, method)(text, refresh=False)
        return self.shown

    def update(self, steps: int) -> None:
        bar = self._live()
        self.n += steps
        if bar is not None:
            bar.update(steps)

    def _set(self, method: str, text: str, refresh: bool) -> None:
        self._text[method] = (text, refresh)
        bar = self._live()
        if bar is not None:
            getattr(bar, method)(text, refresh=refresh)

    def set_postfix_str(self, text: str, refresh: bool = True) -> None:
        self._set("set_postfix_str", text, refresh)

    def set_description_str(self, text: str, refresh: bool = True) -> None:
        self._set("set_description_str", text, refresh)

    def close(self) -> None:
        if self.shown is not None:
            self.shown.close()


class Progress:
    """``with Progress(total, label) as bar: ... bar.advance()``: a ``tqdm.auto`` bar."""

    def __init__(self, total: int, label: str, enabled: bool = True, stream=None,
                 delay: float = DELAY):
        self.label = label
        self.done = 0
        self._bar = _Bar(label, max(int(total), 1), enabled, stream, delay)

    @property
    def total(self) -> int:
        return self._bar.total

    @total.setter
    def total(self, value: int) -> None:
        self._bar.total = max(int(value), 1)

    def __enter__(self) -> Progress:
        return self

    def advance(self, steps: int = 1, note: str = "") -> None:
        steps = min(steps, self.total - self.done)
        self.done += steps
        if note:
            self._bar.set_postfix_str(note[:30], refresh=False)
        self._bar.update(steps)

    def __exit__(self, *exc) -> None:
        self._bar.close()


class StageProgress:
    """Which stages of a build run, on one line: ``build: derive 12/46 g2_5 | compile 3/4
    u_1a2b | 8.1s``. ``stage(name, detail)`` is called (from any thread) as a step starts:
    ``derive`` / ``refit`` per path (``paths`` of them), ``generate``, ``compile`` and
    ``compiled`` per unit compiled ahead, ``final`` per unit of the final build, ``link``
    and ``linked``. The line is a ``tqdm.auto`` bar's text (a widget in Jupyter), redrawn as
    stages start (off a terminal: when a stage starts and at most every 5 s)."""

    ORDER = ("derive", "refit", "generate", "compile", "link")

    def __init__(self, label: str, paths: int, enabled: bool = True, stream=None,
                 delay: float = DELAY):
        import threading

        self.label, self.paths = label, max(int(paths), 1)
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self._bar = _Bar(label, None, enabled, self.stream, delay, "{desc}")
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
        due = self.tty or new or elapsed - self._last_line >= 5.0
        if due:
            self._last_line = elapsed
        self._bar.set_description_str(text[:100], refresh=due)

    def __exit__(self, *exc) -> None:
        self._bar.close()
