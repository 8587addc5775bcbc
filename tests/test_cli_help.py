"""Help a person can scan: ``render --help`` in groups with every default shown, help texts
that name every lens format, and negative numbers wherever a coordinate is."""

from __future__ import annotations

import argparse

import pytest

from flaregen import cli


def _subparser(name: str) -> argparse.ArgumentParser:
    parser = cli.build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices[name]


def test_render_help_is_grouped_and_shows_every_default():
    render = _subparser("render")
    titles = [g.title for g in render._action_groups]
    for title in ("lens and optics", "light and scene", "iris and coatings",
                  "kernels and sampling", "output"):
        assert title in titles
    valued = [a for a in render._actions if a.option_strings and a.nargs != 0
              and "-h" not in a.option_strings]
    assert len(valued) > 30
    missing = [a.option_strings[0] for a in valued if "default" not in (a.help or "")]
    assert not missing, missing
    grouped = {a.dest for g in render._action_groups if g.title != "options"
               for a in g._group_actions}
    assert {a.dest for a in valued} <= grouped  # nothing left in the flat list


def test_help_texts_name_every_lens_format():
    for name in ("render", "info", "ghosts", "accuracy", "generate", "build"):
        text = _subparser(name).format_help()
        assert ".toml / .fx file" not in text.replace("\n", " ")
        assert ".zmx" in text, name


@pytest.mark.parametrize("argv, dest, value", [
    (["accuracy", "doublet", "--fit-light", "-5,2"], "fit_light", (-5.0, 2.0)),
    (["generate", "doublet", "--fit-light", "-5,-2.5"], "fit_light", (-5.0, -2.5)),
    (["build", "doublet", "--fit-light", "-.5,2"], "fit_light", (-0.5, 2.0)),
    (["render", "--light-px", "-12,30"], "light_px", [(-12.0, 30.0)]),
    (["render", "--light", "-8.5,-4.7"], "light", None),
    (["render", "--iris-rotation", "-15"], "iris_rotation_deg", -15.0),
    (["render", "--exposure", "-1.5"], "exposure", -1.5),
])
def test_negative_numbers_are_values(argv, dest, value):
    parser = cli.build_parser()
    args = parser.parse_args(cli._joined_negative_values(argv, cli._value_flags(parser)))
    got = getattr(args, dest)
    if dest == "light":
        assert (got[0].theta_x_deg, got[0].theta_y_deg) == (-8.5, -4.7)
    else:
        assert got == value


def _names(parser: argparse.ArgumentParser) -> set[str]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return set(action.choices)


def test_each_command_builds_from_its_own_module():
    from flaregen.commands import COMMANDS

    assert _names(cli.build_parser()) == set(COMMANDS)
    for command in COMMANDS:
        assert command in _names(cli.build_parser(command)), command
    assert _names(cli.build_parser("nonsense")) == set(COMMANDS)  # argparse lists them all


def test_render_parser_imports_neither_codegen_nor_bench():
    import subprocess
    import sys

    code = ("import sys; from flaregen.cli import build_parser; build_parser('render'); "
            "print(' '.join(sorted(sys.modules)))")
    loaded = set(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                check=True).stdout.split())
    for heavy in ("flaregen.accuracy", "flaregen.bench", "flaregen.sequence", "sympy", "dask"):
        assert heavy not in loaded, heavy
