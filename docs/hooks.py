"""mkdocs hooks of the flaregen documentation: the pages that are made from the code.

- ``<!-- fg:cli -->`` in a page becomes the command-line reference, walked from the parser
  of :mod:`flaregen.cli` (every command, its options, defaults and help): never copied.
- ``<!-- fg:plan -->`` becomes the render plan's fields, types and accepted ranges, read from
  :mod:`flaregen.render.plan_schema` (the schema both plan checks are made from).
- ``<!-- fg:table FILE KIND -->`` becomes a table made from ``src/data/FILE.json`` (a file a
  bench or report command wrote with ``--json``) by the renderer ``KIND`` below, followed by
  the file's stamp: the machine, the date, the flaregen version and the command.
- The pictures ``docs/*.png`` (the README's too) are published under ``img/``.

A directive naming a missing file, kind or key fails the build.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import shlex
from pathlib import Path

from mkdocs.structure.files import File

DOCS = Path(__file__).resolve().parent
DATA = DOCS / "src" / "data"
DIRECTIVE = re.compile(r"<!--\s*fg:(cli|plan|table)\s*([^>]*?)\s*-->")


# -- pictures ---------------------------------------------------------------------------------
def on_files(files, config):
    for png in sorted(DOCS.glob("*.png")):
        files.append(File.generated(config, f"img/{png.name}", abs_src_path=str(png)))
    return files


def on_page_markdown(markdown, page, config, files):
    def replace(match):
        kind, args = match.group(1), match.group(2).split()
        if kind == "cli":
            return cli_reference()
        if kind == "plan":
            return plan_reference()
        if len(args) != 2:
            raise ValueError(f"{page.file.src_uri}: fg:table takes FILE KIND, got {args}")
        return table(*args)

    return DIRECTIVE.sub(replace, markdown)


# -- the command line ---------------------------------------------------------------------------
def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _default(action) -> str:
    value = action.default
    if value in (None, argparse.SUPPRESS) or isinstance(action, argparse._StoreTrueAction):
        return ""
    if isinstance(value, list | tuple):
        value = ",".join(str(v) for v in value) or "(none)"
    return f"`{value}`"


def _name(action) -> str:
    if not action.option_strings:
        if action.choices is not None and action.metavar is None:
            return f"`{{{','.join(map(str, action.choices))}}}`"
        return f"`{action.metavar or action.dest}`"
    flags = ", ".join(action.option_strings)
    if action.nargs == 0:
        return f"`{flags}`"
    if action.choices is not None and action.metavar is None:
        return f"`{flags} {{{','.join(map(str, action.choices))}}}`"
    metavar = action.metavar or action.dest.upper()
    if action.nargs in ("+", "*"):
        metavar += " ..."
    return f"`{flags} {metavar}`"


def _options_table(parser, formatter, actions) -> list[str]:
    lines = ["| option | default | what it does |", "|---|---|---|"]
    for action in actions:
        skipped = isinstance(action, argparse._HelpAction | argparse._SubParsersAction)
        if action.help == argparse.SUPPRESS or skipped:
            continue
        helptext = formatter._expand_help(action) if action.help else ""
        lines.append(f"| {_name(action)} | {_default(action)} | {_cell(helptext)} |")
    return lines if len(lines) > 2 else []


def _command(name: str, parser: argparse.ArgumentParser, summary: str | None) -> list[str]:
    formatter = parser._get_formatter()
    out = [f"{'##' if ' ' not in name else '###'} `flaregen {name}`", ""]
    if summary:
        out += [summary[0].upper() + summary[1:] + ".", ""]
    if parser.description and parser.description != summary:
        out += [parser.description, ""]
    usage = parser.format_usage().strip().removeprefix("usage: ")
    out += ["```text", usage, "```", ""]
    plain, groups = [], []
    for group in parser._action_groups:
        actions = [a for a in group._group_actions if not isinstance(a, argparse._HelpAction)]
        if group.title in ("positional arguments", "options", "optional arguments"):
            plain += actions
        elif actions:
            groups.append((group, actions))
    out += [*_options_table(parser, formatter, plain), ""]
    for group, actions in groups:  # argument groups, each under its title
        out += [f"**{group.title}**", ""]
        if group.description:
            out += [group.description, ""]
        out += [*_options_table(parser, formatter, actions), ""]
    for action in parser._actions:  # sub-commands of a command (flaregen cache info|clean)
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for sub_name, sub_parser in action.choices.items():
                out += _command(f"{name} {sub_name}", sub_parser, helps.get(sub_name))
    return out


def cli_reference() -> str:
    from flaregen.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    summaries = {a.dest: a.help for a in sub._choices_actions}
    out = ["```text", parser.format_usage().strip().removeprefix("usage: "), "```", "",
           parser.description or "", "",
           "| command | what it does |", "|---|---|"]
    out += [f"| [`{name}`](#flaregen-{name}) | {_cell(summaries.get(name, ''))} |"
            for name in sub.choices]
    out.append("")
    for name, subparser in sub.choices.items():
        out += _command(name, subparser, summaries.get(name))
    return "\n".join(out)


# -- measurement tables ---------------------------------------------------------------------------
def _num(value, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool) or not isinstance(value, int | float):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return "inf" if value > 0 else str(value)
    if isinstance(value, int):
        return str(value)
    if value == 0:
        return "0"
    if abs(value) >= 10 ** digits:
        return f"{value:.0f}"
    return f"{value:.{digits}g}"


def _md(head: list[str], rows: list[list]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head),
            *("| " + " | ".join(_cell(c) for c in row) + " |" for row in rows)]


# -- the render plan ----------------------------------------------------------------------------
def plan_reference() -> str:
    """A table per part of the plan: each checked field, its type and what it accepts."""
    from flaregen.render import plan_schema as schema

    types = {"i4": "int32", "i8": "int64", "u8": "uint64", "f8": "float64"}

    def row(c, prefix: str) -> list[str]:
        name = f"`{prefix}{c.path}" + (f"[{c.shape}]`" if c.shape else "`")
        accepted = "any" if c.accept is None else str(c.accept)
        if c.count:
            counter, factor = c.count
            accepted += f" (the first {f'{factor} x ' if factor > 1 else ''}{counter})"
        return [name, types[c.dtype], accepted]

    def rows(columns, prefix=""):
        return [row(c, prefix) for c in columns]

    out = ["**Configuration**", "", *_md(["field", "type", "accepted"], rows(schema.CONFIG))]
    for table, columns in schema.TABLES.items():
        out += ["", f"**{table}** (one row each)", "",
                *_md(["column", "type", "accepted"], rows(columns, f"{table}[i]."))]
    return "\n".join(out) + "\n"


def _stamp(data: dict, name: str) -> str:
    s = data.get("stamp")
    if not s:
        raise ValueError(f"data/{name}.json has no stamp: write it with the command's --json")
    m = s["machine"]
    root = str(DOCS.parent) + "/"
    command = [a.removeprefix(root) for a in s["command"]]  # paths as from the repository
    flags = ", ".join(m.get("flags") or []) or "no vector flags"
    load = ("" if s.get("load_average") is None
            else f"; load average {s['load_average']:.1f} when it was written")
    return (f"*Measured on {s['date']} with flaregen {s['flaregen']} on {m['cpu']}, "
            f"{m['cores']} cores ({flags}), {m['os']}: `{shlex.join(command)}` "
            f"(`docs/src/data/{name}.json`){load}.*")


def _kernels(d):
    rows = [r for r in d["rows"] if r["threads"] == 1]
    most = max(r["threads"] for r in d["rows"])
    wide = {(r["system"], r["form"]): r["ns_per_ray"] for r in d["rows"] if r["threads"] == most}
    head = ["system", "degree", "form", "terms", "ns/ray, 1 thread",
            f"ns/ray, {most} threads", "mul+add / fma", "of FMA peak", "x table",
            "x monomial", "x NumPy", "x numba", "max error px"]
    return _md(head, [[r["system"], r["degree"], r["form"], r["terms"],
                       _num(r["ns_per_ray"]), _num(wide.get((r["system"], r["form"]))),
                       f"{r['muls'] + r['adds']} / {r['fmas']}",
                       f"{100 * r['fma_peak_fraction']:.0f}%", _num(r["speedup_vs_table"]),
                       _num(r["speedup_vs_monomial"]), _num(r["speedup_vs_numpy"]),
                       _num(r["speedup_vs_numba"]), _num(r["max_error_px"])] for r in rows])


def _baselines(d):
    seen, rows = set(), []
    for r in d["rows"]:
        if r["system"] not in seen:
            seen.add(r["system"])
            rows.append([r["system"], r["degree"], _num(r["numpy_ns_per_ray"]),
                         _num(r["numba_ns_per_ray"]), _num(r["trace_ns_per_ray"])])
    return _md(["system", "degree", "NumPy GEMM", "numba Horner", "exact tracer"], rows)


def _sweep(d):
    if not d["sweep"]:
        raise ValueError("this bench file has no pruning sweep (it was run with --no-sweep)")
    return _md(["pass", "terms", "ns/ray", "speed-up", "max error px", "image L-inf / max"],
               [[s["method"] if s["method"] == "none" else f"{s['method']}:{s['level']}",
                 s["terms"], _num(s["ns_per_ray"]), _num(s["speedup"]),
                 _num(s["max_error_px"]), _num(s["image_linf_relative"], 2)]
                for s in d["sweep"]])


def _machine(d):
    m = d["machine"]
    return _md(["what", "value"], [
        ["measured FMA peak (float32, one core)",
         f"{m['fma_peak_gfma_per_s_per_core']:.1f} G FMA/s (best of {m['fma_peak_runs']} runs)"],
        ["compiler", f"`{' '.join(m['compiler_argv'])}` ({m['compiler_version']})"],
        ["flags", f"`{' '.join(m['compiler_flags'])}`"],
        ["NumPy / numba", f"{m['numpy']} / {m['numba'] or 'not installed'}"]])


def _render(d):
    r, scene = d["render"], d["scene"]
    return _md(["what", "measured"], [
        ["scene", f"{scene['lens']} at f/{_num(scene.get('fstop'))}, {r['width']}x{r['height']}, "
                  f"{r['paths']} paths x {r['wavelengths']} wavelengths, warm kernels"],
        ["raster render (wall, median)", f"{_num(r['raster_seconds'])} s"],
        ["native time: grid evaluation / rasterisation / accumulation (thread-s)",
         f"{_num(r['raster_kernel_seconds'])} / {_num(r['raster_raster_seconds'])} / "
         f"{_num(r['raster_accumulate_seconds'])} s"],
        ["covered pixels, cost per covered pixel",
         f"{r['raster_pixels']:.3g}, {_num(r['raster_ns_per_pixel'])} ns"],
        ["splat render at its default samples", f"{_num(r['splat_seconds'])} s at "
         f"{r['splat_samples']} samples, noise {_num(r['splat_noise'])}"],
        ["splat at the raster's noise bound (extrapolated)",
         f"{r['splat_samples_at_target']:.3g} samples, {_num(r['splat_seconds_at_target'])} s: "
         f"raster {_num(r['speedup_at_equal_noise'])}x faster"],
        ["exact render (`--exact`), wall", f"{_num(r['exact_seconds'])} s, "
         f"{_num(r['exact_over_poly'])}x the raster render"],
        ["polynomial against exact: image cosine, energy ratio",
         f"{r['exact_cosine']:.6f}, {r['exact_energy_ratio']:.5f}"]])


def _builds(d):
    rows = []
    for run in d["runs"]:
        cpu = run["compile_cpu"]

        def med(key, cpu=cpu):
            values = sorted(c.get(key, 0.0) if key else sum(c.values()) for c in cpu)
            return values[len(values) // 2] if values else None
        rows.append([run["label"], f"`{shlex.join(run['args'])}`",
                     " / ".join(_num(t) for t in run["cold_s"]),
                     " / ".join(_num(t) for t in run["warm_s"]), _num(med("units"), 2),
                     _num(med("registry"), 2), _num(med("stamp"), 2), _num(med("link"), 2),
                     _num(med(None), 2)])
    return _md(["scene", "arguments", "cold s", "warm s", "compiler CPU-s: units",
                "registry", "ABI stamp", "link", "all"], rows)


def _pruning(d):
    return _md(["path", "degree", "method", "level", "terms", "max px", "max px after refit"],
               [[r["path"], r["degree"], r["method"], r["level"], r["terms"],
                 _num(r["max_px"]), _num(r["refit_max_px"])] for r in d["rows"]])


def _refit(d):
    degrees = d["settings"]["degrees"]
    head = ["path"] + [f"{w} {k}" for k in degrees for w in ("Taylor", "refit", "gain")]
    return _md(head, [[r["path"]] + [c for k in degrees for c in (
        _num(r[f"taylor{k}"]), _num(r[f"refit{k}"]), f"{_num(r[f'gain{k}'], 2)}x")]
        for r in d["rows"]])


def _coating(d):
    base = {}
    rows = []
    for r in d["rows"]:
        base.setdefault(r["scene"], r["power"])
        rows.append([r["scene"], r["model"], r["ghosts"], f"{r['across_std_deg']:.1f} deg",
                     f"{r['within_median_deg']:.1f} deg", f"{r['median_saturation']:.2f}",
                     f"{r['power'] / base[r['scene']]:.3f}"])
    return _md(["scene", "reflectance", "ghosts", "hue spread across ghosts",
                "hue spread within a ghost (median)", "median saturation",
                "ghost power vs normal"], rows)


def _piecewise(d):
    rows = []
    for r in d["rows"]:
        chosen = ([r["kind"], r["degree"], r["pieces"], r["terms"], r["flops"], _num(r["ns"]),
                   _num(r["max_px"]), _num(r["p999_px"])] if "kind" in r
                  else ["none within the target"] + ["-"] * 7)
        rows.append([r["path"], *chosen, r["single_kind"], r["single_terms"],
                     _num(r["single_ns"]), _num(r["single_max_px"])])
    return _md(["path", "chosen", "degree", "pieces", "terms", "FP ops", "ns/ray", "max px",
                "p99.9 px", "single polynomial", "terms", "ns/ray", "max px"], rows)


def _sequence(d):
    return _md(["what", "measured"], [
        ["shot", f"{d['frames']} frames, {d['width']} px wide, {d['wavelengths']} wavelengths, "
                 f"medians of {d['repeats']} runs"],
        ["sequential loop, all cores per frame", f"{_num(d['sequential_seconds'])} s"],
        ["sequential loop, one thread per frame", f"{_num(d['sequential_one_thread_seconds'])} s"],
        [f"local Dask cluster, {d['workers']} workers x 1 thread",
         f"{_num(d['dask_seconds'])} s ({_num(d['speedup'])}x the loop; start-up "
         f"{_num(d['cluster_startup_seconds'])} s apart)"],
        ["CPU seconds of the frames: one-thread loop / workers",
         f"{_num(d['cpu_seconds_one_thread_loop'])} / {_num(d['cpu_seconds_dask_frames'])} s"],
        ["kernel sets built in the client (first run, its seconds) / on the workers",
         f"{d['client_builds_first_run']['compiled']} ({_num(d['build_seconds_first_run'])} s) / "
         f"{d['worker_builds_first_run']['compiled']}"],
        ["load average (1 min) before, after",
         ", ".join(f"{v:.2f}" for v in d["load_average"])]])


TABLES = {
    ("bench-kernels", "kernels"): _kernels, ("bench-kernels", "baselines"): _baselines,
    ("bench-kernels", "sweep"): _sweep, ("bench-kernels", "machine"): _machine,
    ("bench-render", "summary"): _render, ("bench-build", "runs"): _builds,
    ("report-pruning", "rows"): _pruning, ("report-refit", "rows"): _refit,
    ("report-coating", "rows"): _coating, ("bench-piecewise", "paths"): _piecewise,
    ("bench-sequence", "summary"): _sequence,
}


def table(name: str, kind: str) -> str:
    if (name, kind) not in TABLES:
        raise ValueError(f"fg:table {name} {kind}: no such table; known: "
                         f"{', '.join(' '.join(k) for k in TABLES)}")
    data = json.loads((DATA / f"{name}.json").read_text("utf-8"))
    return "\n".join([*TABLES[name, kind](data), "", _stamp(data, name), ""])
