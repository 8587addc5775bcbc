"""Cache keys: a content hash of everything that reaches the compiler, computed without it.

Takes generated sources, the compiler, the flags and the runtime directory; returns a
:class:`BuildPlan`: one :class:`Unit` per translation unit of a kernel library (each ``.cpp``
of the sources, and the library's ABI stamp ``fg_abi.cpp``) with its object key, and the
library's key over them.

An object key hashes the unit's text, the kernel ABI headers it can include
(``flaregen_kernel*.h``; the renderer's headers are the prebuilt core's, so a renderer change
recompiles nothing here), the ABI stamp (``FG_ABI_VERSION`` and the kernel header's
sha256), the generated non-``.cpp`` files (for generated units), the flags, the compiler's
version line, the host CPU (when a flag says ``native``) and flaregen's version. The library
key hashes the object keys (by file name) and the link flags. Include directories' paths are
left out: their contents are covered by the texts and versions.
"""

from __future__ import annotations

import hashlib
import json
import platform
from dataclasses import dataclass
from pathlib import Path, PurePath

from .._version import __version__
from ..errors import InputError
from .compiler import Compiler, link_flags
from .core import KERNEL_HEADER, abi_stamp

__all__ = ["STAMP", "BuildPlan", "Unit", "plan_build"]

STAMP = "fg_abi.cpp"  # the ABI stamp unit every kernel library is linked with
KERNEL_HEADERS = "flaregen_kernel"  # flaregen_kernel.h, flaregen_kernel_impl.h


@dataclass(frozen=True)
class Unit:
    """One translation unit: ``name`` its file name, ``key`` its object key, ``side_files``
    the generated files it may include (written beside it), ``runtime`` True for the ABI
    stamp (a unit of the runtime, not of the sources)."""

    name: str
    text: str
    key: str
    includes: tuple[Path, ...]
    side_files: tuple[tuple[str, str], ...] = ()
    runtime: bool = False


@dataclass(frozen=True)
class BuildPlan:
    """What one kernel library build compiles (``units``, the ABI stamp first) and links,
    its key, and the ABI stamp (version, kernel header digest) it is built for."""

    units: tuple[Unit, ...]
    flags: tuple[str, ...]
    link_flags: tuple[str, ...]
    key: str
    abi: tuple[int, str] = (0, "")


def plan_build(files: tuple[tuple[str, str], ...], compiler: Compiler, flags: tuple[str, ...],
               runtime_dir: Path) -> BuildPlan:
    """Keys of every unit and of the library for ``files`` ((name, text) pairs)."""
    from ..codegen.emit import abi_stamp_text

    sources, side = _split(files)
    headers = _kernel_headers(runtime_dir)
    version, digest = abi_stamp(runtime_dir)
    common = {"flags": list(flags), "compiler": compiler.version, "flaregen": __version__,
              "host": _host(flags), "headers": headers, "abi": [version, digest]}
    includes = (runtime_dir,)
    stamp = abi_stamp_text(digest)
    units = [Unit(STAMP, stamp, _digest({**common, "source": _sha(stamp)}), includes,
                  runtime=True)]
    side_digest = [[name, _sha(text)] for name, text in side]
    for name, text in sources:
        key = _digest({**common, "source": _sha(text), "side_files": side_digest})
        units.append(Unit(name, text, key, includes, side))
    linked = link_flags(flags)
    # The stamp is named apart from the generated units, which may also be fg_abi.cpp.
    entries = sorted([("runtime/" + u.name if u.runtime else u.name), u.key] for u in units)
    key = _digest({"objects": entries, "link_flags": list(linked)})
    return BuildPlan(tuple(units), flags, linked, key, (version, digest))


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


def _kernel_headers(runtime_dir: Path) -> list[list[str]]:
    if not (runtime_dir / KERNEL_HEADER).is_file():
        raise InputError(f"runtime directory {runtime_dir} has no {KERNEL_HEADER}")
    paths = sorted(p for p in runtime_dir.glob(KERNEL_HEADERS + "*.h") if p.is_file())
    return [[p.name, _sha(p.read_bytes())] for p in paths]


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
