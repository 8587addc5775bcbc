"""flaregen's TOML lens format (``docs/src/reference/lens-format.md``): text in, Lens out."""

from __future__ import annotations

from ...errors import LensSpecError
from ...parsing import parse_toml
from ..model import Lens
from ..spec import lens_from_dict

__all__ = ["read_toml"]


def read_toml(text: str, source: str, lenient: bool = False) -> Lens:
    """The lens of a TOML lens file's ``text`` (``source`` names it in errors)."""
    return lens_from_dict(parse_toml(text, source, LensSpecError), source, lenient=lenient)
