"""The ``flaregen`` command line: argparse subcommands over the public API.

Every :class:`~flaregen.errors.FlaregenError` becomes one line on stderr and exit status 2;
warnings print as ``flaregen: warning: ...``. Commands live in :mod:`flaregen.commands`.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import warnings

from ._version import __version__
from .errors import FlaregenError

__all__ = ["main"]


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"flaregen: warning: {message}", file=sys.stderr)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The CLI's parser: every subcommand, or with ``command`` (the first word of the command
    line) only the subcommands of its module, so that running one imports no other."""
    from .commands import register_all

    parser = argparse.ArgumentParser(prog="flaregen", description=(
        "Compile lens prescriptions into polynomial-optics C++ kernels and render "
        "physically based lens flares."))
    parser.add_argument("--version", action="version", version=f"flaregen {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    register_all(sub, command)
    return parser


_NEGATIVE = re.compile(r"^-(\d|\.\d)[\d.,eE+-]*$")  # -5,2 / -8.5,-4.7 / -1e-3


def _value_flags(parser: argparse.ArgumentParser) -> set[str]:
    """Every option string of ``parser`` and its subcommands that takes a value."""
    flags: set[str] = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                flags |= _value_flags(sub)
        elif action.option_strings and action.nargs != 0:
            flags.update(action.option_strings)
    return flags


def _joined_negative_values(argv: list[str], flags: set[str]) -> list[str]:
    """``--light -8.5,-4.7`` as ``--light=-8.5,-4.7`` for every option that takes a value
    (``flags``): argparse takes a value that starts with '-' for an option."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        if argv[i] in flags and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
            continue
        out.append(argv[i])
        i += 1
    return out


#: flags whose meaning moved to another name: the old spelling with a value -> the message
_RENAMED = {"--per-light": "--per-light is a switch (flaregen render: per-light kernels for "
                           "each point light) and takes no value; kernels fitted to a light "
                           "at field angles TX,TY are --fit-light TX,TY (accuracy, generate, "
                           "build)"}


def _renamed_flag(argv: list[str]) -> str | None:
    """The message for an old flag given with a value (``--per-light 6,3``), or None."""
    for i, arg in enumerate(argv):
        flag, _, joined = arg.partition("=")
        if flag in _RENAMED:
            after = argv[i + 1] if i + 1 < len(argv) else ""
            if joined or (after and not after.startswith("--") and "," in after):
                return _RENAMED[flag]
            if argv[:1] != ["render"]:
                return _RENAMED[flag]
    return None


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    warnings.showwarning = _show_warning
    raw = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(raw[0] if raw else None)
    renamed = _renamed_flag(raw)
    if renamed is not None:
        parser.exit(2, f"flaregen: error: {renamed}\n")
    args = parser.parse_args(_joined_negative_values(raw, _value_flags(parser)))
    args.argv = ["flaregen", *raw]  # the command as given, for the stamp of measurement files
    try:
        result = args.run(args)
    except FlaregenError as exc:
        print(f"flaregen: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("flaregen: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `flaregen ghosts LENS | head`
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    return int(result or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
