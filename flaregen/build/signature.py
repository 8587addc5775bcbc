"""Cache keys: a content hash of everything that reaches the compiler, computed without it.

Takes generated sources, the compiler, the flags and the runtime directory; returns a
:class:`BuildPlan`: one :class:`Unit` per translation unit (each ``.cpp`` of the sources, and
the runtime's ``bindings.cpp``) with its object key, and the module key over them.

An object key hashes the unit's text, the runtime headers it can include (every ``*.h`` and
``*.hpp`` for the bindings unit; the kernel ABI headers ``flaregen_kernel*.h`` for generated
units, so a renderer change recompiles only the bindings), the generated non-``.cpp`` files
(for generated units), the flags, the compiler's version line,
the host CPU (when a flag says ``native``), flaregen's version and, for the bindings unit,
pybind11's and Python's versions and the extension suffix. The module key hashes the object
keys (by file name) and the link flags. Include directories' paths are left out: their
contents are covered by the texts and versions.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path, PurePath

from .._version import __version__
from ..errors import InputError
from .compiler import Compiler, include_dirs, link_flags

__all__ = ["BINDINGS", "BuildPlan", "Unit", "plan_build"]

BINDINGS = "bindings.cpp"
KERNEL_HEADERS = "flaregen_kernel"  # flaregen_kernel.h, flaregen_kernel_impl.h
_HEADER_SUFFIXES = (".h", ".hpp")


@dataclass(frozen=True)
class Unit:
    """One translation unit: ``name`` its file name, ``key`` its object key, ``side_files``
    the generated files it may include (written beside it), ``bindings`` True for the
    runtime's bindings unit."""

    name: str
    text: str
    key: str
    includes: tuple[Path, ...]
    side_files: tuple[tuple[str, str], ...] = ()
    bindings: bool = False


@dataclass(frozen=True)
class BuildPlan:
    """What one module build compiles (``units``, bindings first) and links, and its key."""

    units: tuple[Unit, ...]
    flags: tuple[str, ...]
    link_flags: tuple[str, ...]
    key: str


def plan_build(files: tuple[tuple[str, str], ...], compiler: Compiler, flags: tuple[str, ...],
               runtime_dir: Path) -> BuildPlan:
    """Keys of every unit and of the module for ``files`` ((name, text) pairs)."""
    sources, side = _split(files)
    headers = _headers_digest(runtime_dir)
    common = {"flags": list(flags), "compiler": compiler.version, "flaregen": __version__,
              "host": _host(flags)}
    # kernel units include only the kernel ABI headers; the bindings unit includes them all
    kernel_headers = [h for h in headers if PurePath(h[0]).name.startswith(KERNEL_HEADERS)]
    bindings_path = runtime_dir / BINDINGS
    if not bindings_path.is_file():
        raise InputError(f"runtime directory {runtime_dir} has no {BINDINGS}")
    bindings_text = bindings_path.read_text()
    units = [Unit(BINDINGS, bindings_text,
                  _digest({**common, "headers": headers, "source": _sha(bindings_text),
                           **_python_versions()}),
                  include_dirs(runtime_dir, True), bindings=True)]
    side_digest = [[name, _sha(text)] for name, text in side]
    for name, text in sources:
        key = _digest({**common, "headers": kernel_headers, "source": _sha(text),
                       "side_files": side_digest})
        units.append(Unit(name, text, key, include_dirs(runtime_dir, False), side))
    linked = link_flags(flags)
    # The bindings unit is named apart from the generated ones, which may also be bindings.cpp.
    entries = sorted([("runtime/" + u.name if u.bindings else u.name), u.key] for u in units)
    key = _digest({"objects": entries, "link_flags": list(linked)})
    return BuildPlan(tuple(units), flags, linked, key)


def _split(files) -> tuple[list[tuple[str, str]], tuple[tuple[str, str], ...]]:
    seen: set[str] = set()
    sources, side = [], []
    for name, text in files:
        if not isinstance(name, str) or PurePath(name).name != name or name in ("", ".", ".."):
            raise InputError(f"generated file name {name!r} must be a plain file name")
        if name in seen:
            raise InputError(f"generated file {name!r} appears twice")
        if not isinstance(text, str):
            raise InputError(f"generated file {name!r}: text must be a str, "
                             f"got {type(text).__name__}")
        seen.add(name)
        (sources if name.endswith(".cpp") else side).append((name, text))
    if not sources:
        raise InputError("generated sources hold no .cpp file to compile "
                         f"(files: {sorted(seen) or 'none'})")
    return sorted(sources), tuple(sorted(side))


def _headers_digest(runtime_dir: Path) -> list[list[str]]:
    if not runtime_dir.is_dir():
        raise InputError(f"runtime directory {runtime_dir} does not exist")
    paths = sorted(p for p in runtime_dir.rglob("*") if p.suffix in _HEADER_SUFFIXES
                   and p.is_file())
    return [[p.relative_to(runtime_dir).as_posix(), _sha(p.read_bytes())] for p in paths]


def _python_versions() -> dict[str, str]:
    import pybind11

    return {"pybind11": pybind11.__version__, "python": sys.version,
            "ext_suffix": str(sysconfig.get_config_var("EXT_SUFFIX")),
            "soabi": str(sysconfig.get_config_var("SOABI"))}


def _host(flags: tuple[str, ...]) -> str:
    """The CPU that ``-march=native`` (or similar) targets, so that a cache shared between
    machines never hands out objects built for another CPU; empty without such a flag."""
    if not any(f.endswith("=native") for f in flags):
        return ""
    cpu = ""
    try:
        with open("/proc/cpuinfo") as info:
            wanted = ("model name", "flags", "Features", "CPU part")
            cpu = "".join(sorted({line for line in info if line.startswith(wanted)}))
    except OSError:
        cpu = platform.processor()
    return f"{platform.machine()} {_sha(cpu)}"


def _sha(data: str | bytes) -> str:
    return hashlib.sha256(data.encode() if isinstance(data, str) else data).hexdigest()


def _digest(fields: dict) -> str:
    return _sha(json.dumps(fields, sort_keys=True))
