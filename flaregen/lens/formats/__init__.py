"""The lens formats, and loading a lens by name or path.

Each format reads a file into the spec dictionary of :func:`flaregen.lens.spec.lens_from_dict`
(or writes one): flaregen's TOML (:mod:`.toml`), Hanika's ``.fx`` (:mod:`.fx`), Zemax ``.zmx``
(:mod:`.zmx`), a patent lens database in JSON (:mod:`.lensdb`); :mod:`.writer` writes TOML and
``.zmx``. Files are read by :mod:`.files` (regular files of at most 10 MiB). The formats stand
on the lens model; nothing in the model depends on them.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

from ...errors import LensSpecError
from ..model import Lens
from ..spec import lens_from_dict
from .files import MAX_FILE_BYTES, read_bytes, read_text
from .fx import parse_fx
from .lensdb import read_lensdb
from .toml import read_toml
from .zmx import parse_zmx

__all__ = ["MAX_FILE_BYTES", "bundled_lenses", "load_lens"]


def _library():
    return resources.files("flaregen.lens").joinpath("library")


def bundled_lenses() -> dict[str, str]:
    """Names of the bundled lenses and their descriptions."""
    out = {}
    for entry in sorted(_library().iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text("utf-8"))
            out[entry.name[:-5]] = data.get("description", "")
    return out


def _bundled(name: str):
    """The bundled lens file called ``name``, or None."""
    if "/" in name or "\\" in name or "\0" in name or name.endswith((".toml", ".fx")):
        return None
    entry = _library().joinpath(f"{name}.toml")
    try:
        return entry if entry.is_file() else None
    except (OSError, ValueError):
        return None


def load_lens(name_or_path: str | Path | Lens, *, lenient: bool = False) -> Lens:
    """Load a lens: a bundled name (``flaregen lenses``), a ``.toml``, ``.fx`` or Zemax ``.zmx``
    file, or ``DATABASE.json#NAME`` (a lens of a patent lens database).

    Only a regular file of at most :data:`MAX_FILE_BYTES` (10 MiB) is read. ``lenient`` is
    passed to :func:`~flaregen.lens.spec.lens_from_dict`: strict (the default) refuses any
    inconsistency; lenient clamps an over-wide semi-aperture and a negative edge thickness,
    with a :class:`~flaregen.lens.validate.LensWarning` each.
    """
    if isinstance(name_or_path, Lens):
        return name_or_path
    text_name = str(name_or_path)
    if not text_name.strip():
        raise LensSpecError("the lens name is empty; accepted: a bundled lens name (flaregen "
                            "lenses), a .toml, .fx or .zmx file, or DATABASE.json#NAME")
    bundled = _bundled(text_name)
    if bundled is not None:
        return read_toml(bundled.read_text("utf-8"), f"{text_name} (bundled)", lenient)
    path_text, sep, entry = text_name.rpartition("#")
    if not (sep and path_text.lower().endswith(".json")):  # '#' selects a database entry only
        path_text, entry = text_name, ""
    path = Path(path_text)
    missing = f", and not a bundled lens ({', '.join(bundled_lenses())})"
    suffix = path.suffix.lower()
    if suffix == ".zmx":
        return lens_from_dict(parse_zmx(read_bytes(path, missing), str(path)), str(path),
                              lenient=lenient)
    if suffix == ".json":
        return _from_database(path, entry, lenient)
    text = read_text(path, missing)
    if suffix == ".fx":
        return lens_from_dict(parse_fx(text, str(path)), str(path), lenient=lenient)
    return read_toml(text, str(path), lenient)


def _from_database(path: Path, entry: str, lenient: bool) -> Lens:
    """The lens ``entry`` (``FILE.json#NAME``; may be left out when the file holds one lens)
    of a lens database (see :mod:`.lensdb`)."""
    entries = read_lensdb(path)
    names = [e.name for e in entries]
    if not entry:
        if len(entries) != 1:
            raise LensSpecError(f"{path}: a database of {len(entries)} lenses; name one as "
                                f"{path}#NAME, one of: {', '.join(names[:20])}")
        entry = names[0]
    chosen = next((e for e in entries if e.name == entry), None)
    if chosen is None:
        raise LensSpecError(f"{path}: no lens {entry!r}; the database holds: "
                            f"{', '.join(names[:20])}")
    if chosen.error is not None:
        raise LensSpecError(f"{path}#{entry}: {chosen.error}")
    return lens_from_dict(chosen.spec, f"{path}#{entry}", lenient=lenient)
