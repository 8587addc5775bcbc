"""Every flag of every command comes from the option table (flaregen.settings), and a flag
means one thing: the commands that share a flag share its attribute, whether it is a switch,
its choices, and the table names every variant's base entry."""

from __future__ import annotations

import argparse
from collections import defaultdict

import pytest

from flaregen import cli
from flaregen.poly.transfer import MAX_DEGREE
from flaregen.settings import OPTIONS


def _commands(parser, prefix=()):
    """(command words, parser) of every command and sub-command."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield (*prefix, name), sub
                yield from _commands(sub, (*prefix, name))


def _flag_actions():
    for words, parser in _commands(cli.build_parser()):
        for action in parser._actions:
            if action.option_strings and not isinstance(action, argparse._HelpAction):
                yield " ".join(words), action


def test_every_flag_of_every_command_comes_from_the_table():
    seen = 0
    for command, action in _flag_actions():
        option = getattr(action, "table_option", None)
        assert option is not None, (command, action.option_strings)
        assert OPTIONS[option.name] is option
        assert sorted(action.option_strings) == sorted((option.flag, *option.aliases))
        assert action.dest == (option.dest or option.name)
        seen += 1
    assert seen > 150  # 19 commands with some 8 flags each on average


def test_every_table_entry_is_some_command_s_flag():
    used = {action.table_option.name for _, action in _flag_actions()}
    assert set(OPTIONS) - used == set()


def _families():
    by_flag = defaultdict(list)
    for option in OPTIONS.values():
        by_flag[option.flag].append(option)
    return by_flag


def test_an_alias_is_no_other_flag():
    aliases = {a for o in OPTIONS.values() for a in o.aliases}
    assert aliases.isdisjoint(_families())


@pytest.mark.parametrize("flag", sorted(_families()))
def test_a_flag_means_one_thing(flag):
    family = _families()[flag]
    bases = [o for o in family if o.of is None]
    assert len(bases) == 1, [o.name for o in bases]
    base = bases[0]
    for o in family:
        assert o.of in (None, base.name), o.name
        assert (o.dest or o.name) == (base.dest or base.name), o.name
        assert (o.parse is None) == (base.parse is None), o.name  # a switch everywhere or nowhere
        assert o.choices == base.choices, o.name


def test_an_attribute_has_one_flag():
    flags = defaultdict(set)
    for option in OPTIONS.values():
        flags[option.dest or option.name].add(option.flag)
    assert {dest: f for dest, f in flags.items() if len(f) > 1} == {}


def test_degree_lists_have_one_parser():
    parsers = {OPTIONS[n].parse for n in ("degrees", "bench_degrees", "report_degrees")}
    assert len(parsers) == 1


def _parse(argv):
    parser = cli.build_parser()
    return parser.parse_args(cli._joined_negative_values(argv, cli._value_flags(parser)))


@pytest.mark.parametrize("command", [["accuracy", "doublet"], ["generate", "doublet"],
                                     ["build", "doublet"]])
def test_fit_light_takes_field_angles(command):
    assert _parse([*command, "--fit-light", "6,-3"]).fit_light == (6.0, -3.0)


def test_per_light_is_the_render_switch():
    args = _parse(["render", "--per-light", "--light", "6,3"])
    assert args.per_light is True and args.light[0].theta_x_deg == 6.0


@pytest.mark.parametrize("argv", [
    ["render", "--per-light", "6,3"],
    ["render", "--per-light=6,3"],
    ["accuracy", "doublet", "--per-light", "6,3"],
    ["generate", "doublet", "--per-light", "-5,2"],
    ["build", "doublet", "--per-light"],
])
def test_the_old_per_light_with_angles_says_what_is_accepted(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--fit-light TX,TY" in err and "takes no value" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv, words", [
    (["accuracy", "doublet", "--degree", "3,0"], ["--degree", f"1..{MAX_DEGREE}"]),
    (["bench", "--degree", "x"], ["--degree", "not a list"]),
    (["report", "refit", "doublet", "--degree", "16"], ["--degree", f"1..{MAX_DEGREE}"]),
    (["report", "ghosts", "doublet", "--columns", "65"], ["columns", "1..64"]),
    (["view", "--port", "70000"], ["port", "0..65535"]),
    (["bench", "--frames", "1001"], ["frames", "1..1000"]),
    (["bench", "--forms", "horner,fast"], ["--forms", "horner"]),
    (["ghosts", "doublet", "--bounces", "3"], ["--bounces", "2, 4 or 6"]),
])
def test_bad_values_name_the_flag_and_what_is_accepted(capsys, argv, words):
    with pytest.raises(SystemExit) as exc:
        _parse(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    for word in words:
        assert word in err, err
