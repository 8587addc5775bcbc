"""The C++ compiler: finding it, choosing flags, and running it with logged failures.

Takes the environment (``FLAREGEN_CXX``, ``CXX``, ``FLAREGEN_CXXFLAGS``, ``PATH``) and the
caller's ``flags``; gives a :class:`Compiler` (command prefix and version line), the flag list
to compile with, and two runners: :func:`compile_object` (one translation unit to one object)
and :func:`link_shared` (objects to a shared library). A failed run writes the full compiler
output to a log file and raises :class:`~flaregen.errors.CompilationError`.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path

from ..errors import CompilationError, CompilerNotFoundError, OptionError

__all__ = [
    "DEFAULT_FLAGS",
    "GCC_TUNING",
    "NATIVE_FLAGS",
    "Compiler",
    "FlagChoice",
    "compile_object",
    "find_compiler",
    "include_dirs",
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


def include_dirs(runtime_dir: Path, bindings: bool) -> tuple[Path, ...]:
    """Include directories of a unit: the runtime headers, plus pybind11 and Python headers
    for the bindings unit (kernel units must not depend on them)."""
    if not bindings:
        return (runtime_dir,)
    import pybind11

    return (runtime_dir, Path(pybind11.get_include()), Path(sysconfig.get_paths()["include"]))


def compile_object(compiler: Compiler, source: Path, output: Path, flags: tuple[str, ...],
                   includes: tuple[Path, ...], log_path: Path, label: str) -> None:
    """Compile ``source`` to the object file ``output``; raise CompilationError naming
    ``label`` (the unit's file name) on failure. Runs in the source's directory, so that the
    compiler's messages name the file briefly."""
    cmd = [*compiler.argv, *flags, *(f"-I{d}" for d in includes), "-c", source.name,
           "-o", str(output)]
    _run(cmd, log_path, f"compiling {label} failed", cwd=source.parent)


def link_shared(compiler: Compiler, objects: list[Path], output: Path,
                link_flags: tuple[str, ...], log_path: Path) -> list[str]:
    """Link ``objects`` into the shared library ``output``; returns the command run."""
    cmd = [*compiler.argv, *link_flags, *map(str, objects), "-o", str(output)]
    _run(cmd, log_path, f"linking {output.name} failed")
    return cmd


def link_flags(flags: tuple[str, ...]) -> tuple[str, ...]:
    """The link command's flags: the compile flags plus what makes a Python extension."""
    extra = ("-shared", "-undefined", "dynamic_lookup") if sys.platform == "darwin" else (
        "-shared",)
    return (*flags, *extra)


def _run(cmd: list[str], log_path: Path, what: str, cwd: Path | None = None) -> None:
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, errors="replace", check=False,
                             cwd=cwd)
    except OSError as exc:
        raise CompilerNotFoundError(f"{what}: cannot run {cmd[0]} ({exc}): "
                                    f"{_INSTALL_HINT}") from exc
    if run.returncode == 0:
        return
    output = (run.stderr + run.stdout).rstrip()
    log_path.parent.mkdir(parents=True, exist_ok=True)
    where = f"directory: {cwd}\n" if cwd is not None else ""
    log_path.write_text(f"{where}command: {shlex.join(cmd)}\nexit status: {run.returncode}\n\n"
                        f"{output}\n")
    lines = output.splitlines()
    shown = "\n".join(f"    {line}" for line in lines[:_ERROR_LINES])
    more = len(lines) - _ERROR_LINES
    if more > 0:
        shown += f"\n    ... ({more} more lines in the log)"
    where = f" in {cwd}" if cwd is not None else ""
    raise CompilationError(f"{what} (exit status {run.returncode}){where}:\n{shown}", cmd,
                           str(log_path))
