"""Structured text (TOML, JSON) parsed with every parser failure as one flaregen error.

Takes the text (a leading UTF-8 byte-order mark is dropped), a source name for messages and
the error class to raise (e.g. LensSpecError, ShotError); returns the parsed data. Syntax
errors, integers longer than Python converts (4300 digits) and nesting deeper than the parser
recurses all become ``error("SOURCE: not valid TOML: ...")`` on one line.
"""

from __future__ import annotations

import json
import sys
import tomllib
from collections.abc import Callable
from typing import Any

from .errors import InputError

__all__ = ["parse_json", "parse_toml"]


def _parse(load: Callable[[str], Any], kind: str, nested: str, text: str, source: str,
           error: type[InputError]) -> Any:
    try:
        return load(text.removeprefix("\ufeff"))
    except RecursionError:
        raise error(f"{source}: not valid {kind}: {nested} nested too deeply for the "
                    "parser") from None
    except ValueError as exc:  # the decode errors, or an integer of more than 4300 digits
        message = " ".join(str(exc).split())
        if "integer string conversion" in message:
            message = f"an integer of more than {sys.get_int_max_str_digits()} digits"
        raise error(f"{source}: not valid {kind}: {message[:300]}") from None


def parse_toml(text: str, source: str, error: type[InputError] = InputError) -> dict:
    """The TOML document ``text`` as a dict (see the module docstring)."""
    return _parse(tomllib.loads, "TOML", "arrays or tables", text, source, error)


def parse_json(text: str, source: str, error: type[InputError] = InputError) -> Any:
    """The JSON document ``text`` (see the module docstring)."""
    return _parse(json.loads, "JSON", "arrays or objects", text, source, error)
