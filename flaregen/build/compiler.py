"""The C++ compiler: finding it, choosing flags, and running it with logged failures.

Takes the environment (``FLAREGEN_CXX``, ``CXX``, ``FLAREGEN_CXXFLAGS``, ``PATH``) and the
caller's ``flags``; gives a :class:`Compiler` (command prefix and version line), the flag list
to compile with, and two runners: :func:`compile_object` (one translation unit to one object)
and :func:`link_shared` (objects to a shared library). A failed run writes the full compiler
output to a log file and raises :class:`~flaregen.errors.CompilationError`.

Each compiler process runs in its own process group, dies with the thread that started it
(Linux: ``PR_SET_PDEATHSIG``), is killed with its group when the caller is interrupted, and is
stopped after ``FLAREGEN_COMPILE_TIMEOUT`` seconds (default 600). A :class:`Processes` set
lets a parallel build kill the compilers its other threads are waiting on. However flaregen
dies (SIGKILL included), a watchdog process kills the process groups of its running compilers,
so the driver's own children (``cc1plus``, ``as``, ``ld``) die too: each compiler registers its
group with the watchdog before it executes, and the watchdog ends every registered group
when its pipe from flaregen closes.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path

from ..errors import CompilationError, CompilerNotFoundError, FlaregenError, OptionError
from ..store import env_seconds

__all__ = [
    "DEFAULT_FLAGS",
    "GCC_TUNING",
    "NATIVE_FLAGS",
    "Compiler",
    "FlagChoice",
    "Processes",
    "compile_object",
    "compile_timeout",
    "find_compiler",
    "link_flags",
    "link_shared",
    "portable_flags",
    "requested_flags",
]

NATIVE_FLAGS = ("-march=native", "-mprefer-vector-width=512")
# GCC gives up vectorising a loop with more memory references than this parameter (default
# 40); a batch kernel reads every coefficient from the packed array, so large kernels need it.
GCC_TUNING = ("--param=loop-max-datarefs-for-datadeps=100000",)
OPTIONAL_FLAGS = (NATIVE_FLAGS, GCC_TUNING)
DEFAULT_FLAGS = ("-O3", *NATIVE_FLAGS, *GCC_TUNING, "-ffp-contract=fast", "-fno-math-errno",
                 "-fPIC", "-fvisibility=hidden", "-std=c++17")
_CANDIDATES = ("c++", "g++", "clang++")
_INSTALL_HINT = ("install a C++17 compiler (e.g. `apt-get install g++`) or set FLAREGEN_CXX "
                 "to its path")
_ERROR_LINES = 20
_COMPILE_TIMEOUT = 600.0
_PR_SET_PDEATHSIG = 1
# the watchdog: reads "+PGID" / "-PGID" lines; at end of input (flaregen is gone, however it
# died) it kills every group still registered. It ignores the signals a terminal or a
# process-group kill sends, and runs in a session of its own.
_WATCHDOG = r"""
import os, signal
for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGPIPE):
    signal.signal(s, signal.SIG_IGN)
groups, buf = set(), b""
while True:
    data = os.read(0, 65536)
    if not data:
        break
    *lines, buf = (buf + data).split(b"\n")
    for line in lines:
        if line[:1] == b"+":
            groups.add(int(line[1:]))
        elif line[:1] == b"-":
            groups.discard(int(line[1:]))
for group in groups:
    try:
        os.killpg(group, signal.SIGKILL)
    except OSError:
        pass
"""

_memo_lock = threading.Lock()
_versions: dict[tuple[str, ...], str] = {}
_accepts: dict[tuple[str, ...], bool] = {}


@dataclass(frozen=True)
class Compiler:
    """A C++ compiler: ``argv`` is the command prefix (e.g. ``("/usr/bin/c++",)`` or
    ``("/usr/bin/ccache", "g++")``), ``version`` the first line of its ``--version``."""

    argv: tuple[str, ...]
    version: str


@dataclass(frozen=True)
class FlagChoice:
    """Flags to compile with; ``portable`` is True when they came from the defaults, so the
    native-CPU flags may be dropped for a compiler that rejects them."""

    flags: tuple[str, ...]
    portable: bool


def find_compiler() -> Compiler:
    """The compiler from ``FLAREGEN_CXX``, else ``CXX``, else ``c++``/``g++``/``clang++`` on PATH.

    Raises CompilerNotFoundError when the named or searched compiler does not exist or run.
    """
    for var in ("FLAREGEN_CXX", "CXX"):
        value = os.environ.get(var, "").strip()
        if value:
            argv = shlex.split(value)
            exe = shutil.which(argv[0])
            if exe is None:
                raise CompilerNotFoundError(f"{var}={value!r} is not an executable: "
                                            f"{_INSTALL_HINT}")
            return _identify((exe, *argv[1:]), f"{var}={value!r}")
    for name in _CANDIDATES:
        exe = shutil.which(name)
        if exe is not None:
            return _identify((exe,), name)
    raise CompilerNotFoundError(f"no C++ compiler found on PATH (looked for "
                                f"{', '.join(_CANDIDATES)}): {_INSTALL_HINT}")


def _identify(argv: tuple[str, ...], origin: str) -> Compiler:
    with _memo_lock:
        version = _versions.get(argv)
    if version is None:
        try:
            run = subprocess.run([*argv, "--version"], capture_output=True, text=True,
                                 errors="replace", timeout=60, check=False)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise CompilerNotFoundError(f"{origin} does not run ({exc}): {_INSTALL_HINT}") from exc
        lines = run.stdout.strip().splitlines()
        if run.returncode != 0 or not lines:
            raise CompilerNotFoundError(f"`{shlex.join([*argv, '--version'])}` failed "
                                        f"(exit status {run.returncode}): {_INSTALL_HINT}")
        version = lines[0].strip()
        with _memo_lock:
            _versions[argv] = version
    return Compiler(argv, version)


def requested_flags(flags: str | list[str] | tuple[str, ...] | None) -> FlagChoice:
    """The flags asked for: the defaults (``flags=None``), the defaults plus the words of a
    string, or exactly a given list; then the words of ``FLAREGEN_CXXFLAGS``. ``-fPIC`` is
    always present, since the objects go into a shared library."""
    if flags is None or isinstance(flags, str):
        chosen = [*DEFAULT_FLAGS, *shlex.split(flags or "")]
        portable = True
    elif isinstance(flags, list | tuple) and all(isinstance(f, str) for f in flags):
        chosen = list(flags)
        portable = False
    else:
        raise OptionError(f"flags must be None, a string or a list of strings; got {flags!r}")
    chosen += shlex.split(os.environ.get("FLAREGEN_CXXFLAGS", ""))
    if "-fPIC" not in chosen:
        chosen.append("-fPIC")
    return FlagChoice(tuple(chosen), portable)


def portable_flags(compiler: Compiler, flags: tuple[str, ...]) -> tuple[str, ...]:
    """``flags`` without the optional groups (native-CPU flags, GCC tuning) that ``compiler``
    rejects (each probed once per process and compiler by compiling a one-line file; warns
    when the native flags are dropped)."""
    dropped: set[str] = set()
    for group in OPTIONAL_FLAGS:
        if not set(group) & set(flags):
            continue
        key = (*compiler.argv, *group)
        with _memo_lock:
            ok = _accepts.get(key)
        if ok is None:
            cmd = [*compiler.argv, *group, "-x", "c++", "-c", "-", "-o", os.devnull]
            try:
                run = subprocess.run(cmd, input="int flaregen_probe;\n", capture_output=True,
                                     text=True, timeout=60, check=False)
                ok = run.returncode == 0 and "unrecognized" not in run.stderr
            except (OSError, subprocess.TimeoutExpired):
                ok = False
            with _memo_lock:
                first = key not in _accepts
                _accepts[key] = ok
            if first and not ok and group is NATIVE_FLAGS:
                warnings.warn(f"{compiler.version}: does not accept {' '.join(group)}; "
                              "building portable (slower) kernels without them",
                              RuntimeWarning, stacklevel=3)
        if not ok:
            dropped.update(group)
    return tuple(f for f in flags if f not in dropped)


def compile_object(compiler: Compiler, source: Path, output: Path, flags: tuple[str, ...],
                   includes: tuple[Path, ...], log_path: Path, label: str,
                   processes: Processes | None = None) -> None:
    """Compile ``source`` to the object file ``output``; raise CompilationError naming
    ``label`` (the unit's file name) on failure. Runs in the source's directory, so that the
    compiler's messages name the file briefly."""
    cmd = [*compiler.argv, *flags, *(f"-I{d}" for d in includes), "-c", source.name,
           "-o", str(output)]
    _run(cmd, log_path, f"compiling {label} failed", cwd=source.parent, processes=processes)


def link_shared(compiler: Compiler, objects: list[Path], output: Path,
                link_flags: tuple[str, ...], log_path: Path,
                processes: Processes | None = None) -> list[str]:
    """Link ``objects`` into the shared library ``output``; returns the command run."""
    cmd = [*compiler.argv, *link_flags, *map(str, objects), "-o", str(output)]
    _run(cmd, log_path, f"linking {output.name} failed", processes=processes)
    return cmd


def link_flags(flags: tuple[str, ...]) -> tuple[str, ...]:
    """The link command's flags: the compile flags plus what makes a shared library."""
    extra = ("-shared", "-undefined", "dynamic_lookup") if sys.platform == "darwin" else (
        "-shared",)
    return (*flags, *extra)


def compile_timeout() -> float:
    """Seconds one compiler run may take: ``FLAREGEN_COMPILE_TIMEOUT``, default 600."""
    return env_seconds("FLAREGEN_COMPILE_TIMEOUT", _COMPILE_TIMEOUT)


class Processes:
    """The compiler processes of one build. :meth:`kill_all` kills those running (with
    their process groups) and makes later :meth:`start` calls fail."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._running: set[subprocess.Popen] = set()
        self._killed = False

    def start(self, cmd: list[str], cwd: Path | None) -> subprocess.Popen:
        with self._lock:
            if self._killed:
                raise FlaregenError("build cancelled")
            proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, errors="replace",
                                    process_group=0,
                                    preexec_fn=_die_with_parent(os.getpid(),
                                                                _watchdog.fd()))
            self._running.add(proc)
            return proc

    def forget(self, proc: subprocess.Popen) -> None:
        with self._lock:
            self._running.discard(proc)
        _watchdog.release(proc.pid)

    @property
    def killed(self) -> bool:
        return self._killed

    def kill_all(self) -> None:
        with self._lock:
            self._killed = True
            for proc in self._running:
                _kill(proc)


def _kill(proc: subprocess.Popen) -> None:
    """SIGKILL ``proc`` and its process group, unless it has been reaped."""
    if proc.returncode is not None:
        return
    with contextlib.suppress(OSError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(OSError):
        proc.kill()


def _load_prctl():
    """libc's prctl on Linux (loaded before any fork), else None."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _load_prctl()


class _Watchdog:
    """The watchdog process of this flaregen process (started on first use, again after a
    fork or if it died); :meth:`fd` is the write end of its pipe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._fd: int | None = None
        self._pid = 0

    def fd(self) -> int | None:
        """The pipe to write "+PGID" to (None where the watchdog cannot run)."""
        if not hasattr(os, "killpg"):
            return None
        with self._lock:
            if self._fd is None or self._pid != os.getpid() or self._proc.poll() is not None:
                self._start()
            return self._fd

    def _start(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.close(self._fd)
        self._proc = self._fd = None
        read, write = os.pipe()  # neither end is inherited by the compilers
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-I", "-S", "-c", _WATCHDOG], stdin=read,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        except OSError:
            os.close(write)
        else:
            self._fd, self._pid = write, os.getpid()
        finally:
            os.close(read)

    def release(self, group: int) -> None:
        """The group ``group`` has finished: the watchdog forgets it."""
        with self._lock:
            if self._fd is not None and self._pid == os.getpid():
                with contextlib.suppress(OSError):
                    os.write(self._fd, f"-{group}\n".encode())

    def forget_after_fork(self) -> None:
        """In a forked child (a compiler before its exec too): the parent's watchdog is not
        this process's; it starts its own on first use. The inherited pipe stays open for
        the compiler's preexec_fn and closes at exec (it is close-on-exec)."""
        if self._proc is not None:
            _parents_watchdogs.append(self._proc)  # the parent's to reap, never the child's
        self._proc, self._fd, self._lock = None, None, threading.Lock()


_parents_watchdogs: list = []
_watchdog = _Watchdog()
os.register_at_fork(after_in_child=_watchdog.forget_after_fork)


def _die_with_parent(parent: int, watchdog: int | None):
    """A preexec_fn: the child registers its process group (its own pid) with the watchdog,
    and gets SIGKILL when the thread that started it dies (Linux)."""
    if _PRCTL is None and watchdog is None:
        return None

    def preexec() -> None:
        if watchdog is not None:
            os.write(watchdog, f"+{os.getpid()}\n".encode())
        if _PRCTL is not None:
            _PRCTL(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        if os.getppid() != parent:  # the parent died before this took effect
            os._exit(1)

    return preexec


def _run(cmd: list[str], log_path: Path, what: str, cwd: Path | None = None,
         processes: Processes | None = None) -> None:
    """Run one compiler command; raise CompilationError with its output on failure."""
    processes = processes or Processes()
    timeout = compile_timeout()
    try:
        proc = processes.start(cmd, cwd)
    except OSError as exc:
        raise CompilerNotFoundError(f"{what}: cannot run {cmd[0]} ({exc}): "
                                    f"{_INSTALL_HINT}") from exc
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill(proc)
        stdout, stderr = proc.communicate()
        _fail(cmd, log_path, f"{what}: the compiler did not finish within {timeout:g} s "
              "(FLAREGEN_COMPILE_TIMEOUT sets the limit in seconds)", None, stdout + stderr, cwd)
    except BaseException:
        _kill(proc)
        proc.wait()
        raise
    finally:
        processes.forget(proc)
    if processes.killed:
        raise FlaregenError("build cancelled")  # the caller is raising its own error
    if proc.returncode != 0:
        _fail(cmd, log_path, what, proc.returncode, stderr + stdout, cwd)


def _fail(cmd: list[str], log_path: Path, what: str, status: int | None, output: str,
          cwd: Path | None) -> None:
    """Log a failed run's output and raise CompilationError showing its first lines."""
    output = output.rstrip()
    where = f"directory: {cwd}\n" if cwd is not None else ""
    with contextlib.suppress(OSError):
        log_path.parent.mkdir(parents=True, exist_ok=True)
        log_path.write_text(f"{where}command: {shlex.join(cmd)}\nexit status: "
                            f"{'killed (timeout)' if status is None else status}\n\n"
                            f"{output}\n")
    lines = output.splitlines()
    shown = "\n".join(f"    {line}" for line in lines[:_ERROR_LINES])
    more = len(lines) - _ERROR_LINES
    if more > 0:
        shown += f"\n    ... ({more} more lines in the log)"
    where = f" in {cwd}" if cwd is not None else ""
    status_text = f" (exit status {status})" if status is not None else ""
    raise CompilationError(f"{what}{status_text}{where}:\n{shown}", cmd, str(log_path))
