"""Runs fuzz cases, each in a child process under a memory limit and a timeout.

The parent sends cases ``KIND INDEX`` one at a time to a child (``python -m
tests.fuzz.runner --child``), which rebuilds the case from the seed (tests/fuzz/cases.py),
runs it and answers on its own pipe with the outcome. The child's address space is capped
(``RLIMIT_AS``) and its resident memory read after every case; a case that does not answer
within the timeout is a hang (the child's whole process group is killed), a child that dies
is a crash; either way a fresh child takes the next case. By hand::

    python -m tests.fuzz.runner --cases 1250 --seed 29   # per kind; prints the report
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import resource
import select
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ADDRESS_SPACE = 4 << 30   # RLIMIT_AS of a child (numpy and OpenEXR reserve much more than use)
RESIDENT = 1 << 30        # a case whose resident memory passes this fails
BAD = ("traceback", "output", "wrong", "memory", "hang", "crash")


@dataclass
class Report:
    """Outcome counts per kind, the failed cases (kind, index, outcome, detail) and seconds."""

    counts: dict = field(default_factory=lambda: collections.defaultdict(collections.Counter))
    failures: list = field(default_factory=list)
    seconds: float = 0.0

    def add(self, kind: str, index: int, outcome: str, detail: str) -> None:
        self.counts[kind][outcome] += 1
        if outcome in BAD:
            self.failures.append((kind, index, outcome, detail))

    def total(self) -> int:
        return sum(sum(c.values()) for c in self.counts.values())

    def table(self) -> str:
        lines = [f"fuzz: {self.total()} cases in {self.seconds:.1f} s, "
                 f"{len(self.failures)} bad"]
        for kind, counter in sorted(self.counts.items()):
            lines.append(f"  {kind:10s} " + ", ".join(f"{n} {o}" for o, n in
                                                       sorted(counter.items())))
        lines += [f"  BAD {k} #{i}: {o}: {d[:600]}" for k, i, o, d in self.failures[:20]]
        return "\n".join(lines)


class _Child:
    def __init__(self, seed: int, folder: Path, run_commands: bool):
        read, self._write_end = os.pipe()
        self._log = open(folder / "child.log", "ab")  # noqa: SIM115 - closed in stop()
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO),
                                                           os.environ.get("PYTHONPATH", "")]))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tests.fuzz.runner", "--child", str(seed), str(folder),
             str(int(run_commands)), str(self._write_end)],
            cwd=REPO, env=env, stdin=subprocess.PIPE, stdout=self._log, stderr=self._log,
            pass_fds=(self._write_end,), start_new_session=True)
        os.close(self._write_end)
        self._read, self._buffer = read, b""

    def ask(self, kind: str, index: int, timeout: float) -> tuple[str, str]:
        try:
            self.proc.stdin.write(f"{kind} {index}\n".encode())
            self.proc.stdin.flush()
        except OSError:
            return "crash", f"the child had exited ({self.proc.poll()})"
        deadline = time.monotonic() + timeout
        while b"\n" not in self._buffer:
            left = deadline - time.monotonic()
            ready = select.select([self._read], [], [], max(0.0, left))[0] if left > 0 else []
            if not ready:
                self.stop()
                return "hang", f"no answer within {timeout:g} s"
            data = os.read(self._read, 65536)
            if not data:
                status = self.proc.wait()
                return "crash", f"the child died (exit status {status})"
            self._buffer += data
        line, self._buffer = self._buffer.split(b"\n", 1)
        answer = json.loads(line)
        return answer["outcome"], answer["detail"]

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except OSError:
                self.proc.kill()
        self.proc.wait()
        os.close(self._read)
        self._log.close()


def run_fuzz(cases: list[tuple[str, int]], seed: int, timeout: float = 60.0,
             run_commands: bool = False) -> Report:
    """Run ``cases`` ((kind, index) pairs) in children; returns the report."""
    report = Report()
    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="flaregen-fuzz-") as tmp:
        folder = Path(tmp)
        child = None
        for kind, index in cases:
            if child is None or not child.alive():
                child = _Child(seed, folder, run_commands)
            outcome, detail = child.ask(kind, index, timeout)
            report.add(kind, index, outcome, detail)
            if outcome in ("hang", "crash", "memory"):
                child.stop()
                child = None
        if child is not None:
            child.stop()
    report.seconds = time.monotonic() - start
    return report


def plan(per_kind: int, kinds=None) -> list[tuple[str, int]]:
    """``per_kind`` cases of every kind, interleaved."""
    from .cases import KINDS

    return [(kind, i) for i in range(per_kind) for kind in (kinds or KINDS)]


def _peak_resident_bytes() -> int:
    """This process's peak resident memory since its exec: VmHWM on Linux. (ru_maxrss
    would not do: Linux carries the parent's peak across exec, so a child of a pytest worker
    that had grown past 1 GiB read as too large before it ran anything.)"""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _child_main(seed: int, folder: Path, run_commands: bool, fd: int) -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))
    from .cases import BadOutput, make_case, numeric_options, run_case, seeds

    corpus = seeds(folder)
    options = numeric_options()
    work = folder / f"child-{os.getpid()}"
    work.mkdir()
    out = os.fdopen(fd, "w", buffering=1)
    for line in sys.stdin:
        kind, index = line.split()
        detail = ""
        try:
            case = make_case(kind, int(index), seed, corpus, options)
            detail = case.describe()
            outcome = run_case(case, work, run_commands)
        except MemoryError:
            outcome = "memory"
        except BadOutput as exc:
            outcome, detail = "output", f"{detail} -> {exc}"
        except AssertionError as exc:
            outcome, detail = "wrong", f"{detail} -> {exc}"[:2000]
        except Exception as exc:  # what the harness is looking for
            outcome, detail = "traceback", f"{detail} -> {type(exc).__name__}: {exc}"[:2000]
        if _peak_resident_bytes() > RESIDENT:
            outcome, detail = "memory", f"{detail} -> resident memory above 1 GiB"
        out.write(json.dumps({"outcome": outcome, "detail": detail}) + "\n")
        if outcome == "memory":
            return


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m tests.fuzz.runner")
    parser.add_argument("--cases", type=int, default=100, help="cases per kind")
    parser.add_argument("--seed", type=int, default=29)
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--run-commands", action="store_true")
    parser.add_argument("--kinds", default=None, help="comma-separated kinds (default all)")
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        seed, folder, run, fd = args.child
        _child_main(int(seed), Path(folder), run == "1", int(fd))
        return
    kinds = args.kinds.split(",") if args.kinds else None
    report = run_fuzz(plan(args.cases, kinds), args.seed, args.timeout, args.run_commands)
    print(report.table())
    sys.exit(1 if report.failures else 0)


if __name__ == "__main__":
    main()
