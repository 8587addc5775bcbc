"""The fuzz cases: for each kind of input, seeds (real files of the repository, and images
written here), how a case is made from (seed, index), and what a correct outcome is.

A case's outcome is ``ok`` (a result that holds the reader's invariants), ``rejected`` (a
FlaregenError: at the CLI one line ``flaregen...: error: ...``, exit status 2), or a failure:
``traceback`` (any other exception, or CLI output that is not one error line) or ``wrong`` (a
result that breaks an invariant). Hangs, crashes and memory are judged by the runner.
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import random
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import flaregen as fg
from flaregen.errors import FlaregenError

from ..pngfile import png_bytes
from . import mutate

__all__ = ["KINDS", "BadOutput", "Case", "make_case", "numeric_options", "run_case", "seeds"]

REPO = Path(__file__).resolve().parents[2]
LIBRARY = REPO / "flaregen" / "lens" / "library"
DATA = REPO / "tests" / "data"
SHOT = """lens = "doublet"
frames = [1, 4]
output = "f.####.exr"
[render]
width = 64
wavelengths = 2
[[light]]
keys = [{ frame = 1, x = 1.0, y = 0.5, intensity = 2.0 }, { frame = 4, x = 2.0, y = 1.0 }]
[fstop]
interpolation = "spline"
keys = [{ frame = 1, value = 8.0 }, { frame = 4, value = 11.0 }]
[contact]
every = 2
columns = 3
"""


@dataclass(frozen=True)
class Case:
    """One case: its kind, index, file name and bytes (or, for options, the argv)."""

    kind: str
    index: int
    name: str
    data: bytes = b""
    argv: tuple[str, ...] = ()
    dest: str = ""

    def describe(self) -> str:
        if self.argv:
            return "flaregen " + " ".join(repr(a) if not a or " " in a else a[:80]
                                          for a in self.argv)
        return f"{self.name} ({len(self.data)} bytes): {self.data[:120]!r}"


# -- seeds --------------------------------------------------------------------------------

def _pngs() -> list[bytes]:
    rng = np.random.default_rng(5)
    y, x = np.mgrid[0:12, 0:10]
    grey = ((x * 23 + y * 7) % 256)[..., None]
    return [png_bytes(grey, 0, 8, kinds=[4] * 12),
            png_bytes(rng.integers(1, 65536, (9, 7, 4)), 6, 16),
            png_bytes(rng.integers(0, 16, (8, 11, 1)), 3, 4,
                      palette=rng.integers(1, 256, (16, 3)), trns=[128, 255, 0]),
            png_bytes(rng.integers(0, 2, (10, 13, 1)), 0, 1),
            png_bytes(rng.integers(1, 256, (6, 6, 3)), 2, 8, kinds=[0, 1, 2, 3, 4, 4])]


def _exrs(folder: Path) -> list[bytes]:
    from flaregen.render.images import write_exr

    rng = np.random.default_rng(6)
    out = []
    for k, (shape, half, layers) in enumerate([((8, 8, 3), False, False),
                                              ((5, 12, 3), True, False),
                                              ((6, 4, 3), False, True)]):
        path = folder / f"seed{k}.exr"
        image = rng.uniform(0.05, 1.0, shape).astype(np.float32)
        write_exr(path, image, {"note": "seed", "frame": k}, half=half,
                  layers={"ghosts": image * 0.5} if layers else None)
        out.append(path.read_bytes())
    return out


def seeds(folder: Path) -> dict[str, list[bytes]]:
    """The seed files of every file kind."""
    return {
        "lens-toml": [p.read_bytes() for p in sorted(LIBRARY.glob("*.toml"))],
        "fx": [p.read_bytes() for p in sorted(DATA.glob("*.fx"))],
        "zmx": [p.read_bytes() for p in sorted((DATA / "zmx").glob("*.zmx"))],
        "lensdb": [(DATA / "lensdb" / "three-lenses.json").read_bytes()],
        "shot": [SHOT.encode(), SHOT.split("[fstop]")[0].encode()],
        "png": _pngs(),
        "exr": _exrs(folder),
    }


# -- numeric options ----------------------------------------------------------------------

VALUES = ["0", "-1", "1", "2", "3", "7", "64", "4096", "16385", "1e20", "-0", "0.5", "1.5",
          "nan", "inf", "-inf", "1e-300", "1e308", "9" * 20, "-" + "9" * 20, "9" * 5000,
          "0x10", "1_000", "", " ", "abc", "1,2", "2,2", "2,4,4", "all", "1,all", "top:0",
          "\u0663", "550", "2500", "200", "199.9", "1e6", "1000001", "16777217"]
POSITIONAL = {"accuracy": ["doublet"], "bench": ["doublet"], "build": ["doublet"],
              "generate": ["doublet"], "ghosts": ["doublet"], "report": ["pruning", "doublet"],
              "sequence": ["shot.toml"], "info": ["doublet"]}
SKIP = {"--light", "--exposure"}  # lists of floats with their own tests; the rest is here


@functools.cache
def _parser():
    from flaregen.cli import build_parser

    return build_parser()


def numeric_options() -> list[tuple[str, tuple[str, ...], str, str]]:
    """(command, leading arguments, flag, dest) of every CLI option that parses a value."""
    out = []

    def walk(parser, prefix):
        for action in parser._actions:
            choices = getattr(action, "choices", None)
            if isinstance(choices, dict):  # sub-commands
                for name, sub in sorted(choices.items()):
                    walk(sub, (*prefix, name))
            elif action.option_strings and action.type is not None and action.choices is None:
                flag = action.option_strings[-1]
                if flag not in SKIP and action.type not in (str,):
                    out.append((prefix[0], (*prefix, *POSITIONAL.get(prefix[0], [])), flag,
                                action.dest))

    walk(_parser(), ())
    return sorted(set(out))


# -- making a case ------------------------------------------------------------------------

_SUFFIX = {"lens-toml": ".toml", "fx": ".fx", "zmx": ".zmx", "lensdb": ".json",
           "shot": ".toml", "png": ".png", "exr": ".exr"}
KINDS = ("lens-toml", "fx", "zmx", "lensdb", "shot", "png", "exr", "options")


def make_case(kind: str, index: int, seed: int, corpus: dict, options: list) -> Case:
    """Case ``index`` of ``kind``: the same (seed, kind, index) always gives the same case."""
    rng = random.Random(f"{seed}:{kind}:{index}")
    if kind == "options":
        command, lead, flag, dest = options[index % len(options)]
        value = rng.choice(VALUES) if rng.random() < 0.8 else str(rng.choice(
            [rng.randint(-10, 10**6), rng.uniform(-1e3, 1e4), 2 ** rng.randint(0, 70)]))
        return Case(kind, index, command, argv=(*lead, flag, value), dest=dest)
    source = corpus[kind][index % len(corpus[kind])]
    mutator = {"png": mutate.mutate_png, "exr": mutate.mutate_bytes}.get(kind,
                                                                          mutate.mutate_text)
    data = source if index < len(corpus[kind]) else mutate.mutants(rng, source, mutator)
    return Case(kind, index, f"case{_SUFFIX[kind]}", data)


# -- running a case -----------------------------------------------------------------------

def _cli(argv: list[str]) -> tuple[int, str]:
    """flaregen's exit status and stderr; raises what the CLI does not turn into a message."""
    from flaregen.cli import main

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code
    return code, err.getvalue()


class BadOutput(Exception):
    """The CLI's exit status or error output is not what the project promises."""


def _judge_cli(code, err: str) -> str | None:
    """None for exit 0; 'rejected' for one error line (argparse's usage lines allowed);
    BadOutput for anything else."""
    lines = [line for line in err.splitlines() if line.strip()]
    errors = [line for line in lines if not line.startswith(("flaregen: warning:", "usage:",
                                                             "       ", "  "))]
    if code == 0:
        return None
    if code != 2 or len(errors) != 1 or "Traceback" in err or not (
            errors[0].startswith("flaregen") and ": error: " in errors[0]):
        raise BadOutput(f"exit {code}, stderr: {err[-1500:]}")
    return "rejected"


def _check_lens(lens) -> None:
    from ..test_lens_fuzz import _check_loaded

    _check_loaded(lens)


def _lens(case: Case, path: Path) -> str:
    verdict = _judge_cli(*_cli(["info", str(path)]))
    if verdict:
        return verdict
    _check_lens(fg.load_lens(path))
    return "ok"


def _lensdb(case: Case, path: Path) -> str:
    from flaregen.lens.formats.lensdb import read_lensdb

    verdict = _judge_cli(*_cli(["lenses", "--db", str(path)]))
    if verdict:
        return verdict
    entries = read_lensdb(path)
    for entry in entries:
        assert (entry.spec is None) != (entry.error is None), entry
        assert entry.error is None or "\n" not in entry.error, entry.error
        if entry.spec is not None:
            _check_lens(fg.lens.lens_from_dict(entry.spec, entry.name))
    return "ok"


def _shot(case: Case, path: Path) -> str:
    from flaregen.sequence import Shot

    try:
        frames = Shot.load(path).frames()
    except FlaregenError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path)), str(exc)
        return "rejected"
    numbers = [f.number for f in frames]
    assert numbers == sorted(set(numbers)) and frames, numbers
    for f in frames:
        assert all(math.isfinite(v) for li in f.lights
                   for v in (li.theta_x_deg, li.theta_y_deg, li.intensity)), f.lights
    return "ok"


def _image(case: Case, path: Path) -> str:
    from flaregen.render.images import read_exr
    from flaregen.render.texture import MAX_TEXTURE, read_texture

    try:
        if case.kind == "exr":
            rgb = read_exr(path)
            assert rgb.dtype == np.float32 and rgb.ndim == 3 and rgb.shape[2] == 3, rgb.shape
        tex = read_texture(path)
    except FlaregenError as exc:
        assert "\n" not in str(exc) and str(path) in str(exc), str(exc)
        return "rejected"
    assert tex.dtype == np.float32 and tex.ndim == 2, (tex.dtype, tex.shape)
    assert min(tex.shape) >= 2 and max(tex.shape) <= MAX_TEXTURE, tex.shape
    assert np.isfinite(tex).all() and tex.min() >= 0 and 0 < tex.max() <= 1, tex
    return "ok"


def _option(case: Case, path: Path, run: bool) -> str:
    """Parse the command line; commands cheap enough (``ghosts``, and ``accuracy`` when
    ``run``) are run to the end as well."""
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            args = _parser().parse_args(list(case.argv))
        except SystemExit as exc:
            return _judge_cli(exc.code, err.getvalue()) or "ok"
    _check_parsed(case.argv[-2], case.argv[-1], getattr(args, case.dest))
    if case.name == "ghosts" or (run and case.name == "accuracy"):
        extra = ["--degree", "1", "--ghosts", "primary", "--quiet"] if case.name == "accuracy" \
            else []
        verdict = _judge_cli(*_cli([*case.argv, *extra]))
        return verdict or "ok"
    return "ok"


def _check_parsed(flag: str, text: str, value) -> None:
    """An accepted value is what the text says and is finite (numbers) or a list of such;
    text options (a file, a ghost selection) were checked by their own parsers."""
    if isinstance(value, str):
        return
    values = value if isinstance(value, list | tuple) else [value]
    for v in values:
        assert isinstance(v, int | float) and not isinstance(v, bool), (flag, v)
        assert math.isfinite(v) or flag == "--focus", (flag, text, v)  # focus: inf is infinity
    if isinstance(value, int) and "," not in text and text.strip().lower() != "all":
        assert value == int(text), (flag, text, value)


def run_case(case: Case, folder: Path, run_commands: bool) -> str:
    """The outcome of one case (``ok``/``rejected``); raises on a failure."""
    path = folder / case.name
    if case.kind != "options":
        path.write_bytes(case.data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if case.kind in ("lens-toml", "fx", "zmx"):
            return _lens(case, path)
        if case.kind == "lensdb":
            return _lensdb(case, path)
        if case.kind == "shot":
            return _shot(case, path)
        if case.kind in ("png", "exr"):
            return _image(case, path)
        return _option(case, path, run_commands)
