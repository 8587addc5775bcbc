"""Benchmark: per path the cheapest kernel within a target, timed as compiled kernels in one run.

Takes a lens, a point light, paths and a target (px); for every path builds the cost model's
candidates (:mod:`flaregen.fitting.costmodel`), picks the cheapest within the target, and times, in
one build and one run, the chosen kernel of every path next to the path's best single
polynomial over the whole domain (the refit of the highest degree tried) on the path's
held-out rays at the light's direction: Horner batch kernels, float32, one thread, median of
repeats taken in turn. A piecewise kernel is its compiled piecewise unit (grid lookup, then
blocks of one piece in place and the other rays grouped by piece) on the rays in a pupil
grid's scan order, as the renderer calls it.

Run: ``python -m flaregen.bench.piecewise [LENS] [--light TX,TY] [--ghosts ...]
[--target-px X] [--json FILE]``; prints a Markdown table.
"""

from __future__ import annotations

import argparse
import statistics
import sys

import numpy as np

from ..build import build
from ..codegen import generate
from ..fitting.costmodel import Candidate, candidates, cheapest
from ..fitting.fitdata import heldout
from ..lens import load_lens
from ..path import path_label, path_name
from .machine import write_json

__all__ = ["main", "path_rows", "time_kernels"]

RAYS = 1 << 15


def time_kernels(named: dict, inputs: dict, repeats: int = 15) -> dict[str, float]:
    """ns/ray (median of ``repeats``) of every system in ``named`` on its ``inputs`` (N, 4),
    compiled into one module (Horner, float32). The repeats go round the kernels in turn, so
    that a change of load on a shared machine reaches every kernel alike."""
    module = build(generate(named, form="horner", dtype="float32"))
    runs = {}
    for name, system in named.items():
        x = inputs[name]
        soa = np.ascontiguousarray(np.resize(x, (max(len(x), 1024), 4)).T, dtype=np.float32)
        res = np.empty((system.n_outputs, soa.shape[1]), dtype=np.float32)
        runs[name] = (module.kernel(name).index, soa, res)
    times = {name: [] for name in named}
    for _ in range(repeats):
        for name, (index, soa, res) in runs.items():
            times[name].extend(module.native.time_batch(index, soa, res, 1, 1))
    return {name: statistics.median(t) for name, t in times.items()}


def _timed_entries(label: str, cand: Candidate, data) -> tuple[dict, dict]:
    """The kernel to time for one candidate and its rays (a piecewise kernel gets them in a
    pupil grid's scan order, as the renderer calls it)."""
    x = np.asarray(data.inputs[:RAYS, :4])
    if getattr(cand.system, "pieces", None) is not None:
        x = _scan_order(x)
    return {label: cand.system}, {label: x}


def _build_seconds(found: list[Candidate], best: Candidate) -> float:
    """What building ``best`` costs: a per-light polynomial's fits of every degree tried up
    to it (they share their traced rays), or the candidate's own seconds."""
    if best.kind != "per-light":
        return best.build_s
    tried = [c for c in found if c.kind == "per-light"]
    return sum(c.build_s for c in tried[:tried.index(best) + 1])


def path_rows(lens, light, paths, target_px: float, progress=None) -> list[dict]:
    """One row per path: the chosen candidate and the best single polynomial, with ns/ray."""
    chosen = []
    for path in paths:
        found = candidates(lens, path, light, target_px)
        best = cheapest(found, target_px)
        single = [c for c in found if c.kind == "refit"][-1]
        chosen.append((path, found, best, single))
        if progress:
            progress(f"{path_label(path)}: {best.kind if best else 'none'}")
    named, inputs = {}, {}
    for path, _, best, single in chosen:
        data = heldout(lens, path, 550.0, light)
        for tag, cand in (("best", best), ("single", single)):
            if cand is not None:
                n, i = _timed_entries(f"{path_name(path)}_{tag}", cand, data)
                named.update(n)
                inputs.update(i)
    ns = time_kernels(named, inputs)
    rows = []

    def ns_of(path, tag):
        return ns.get(f"{path_name(path)}_{tag}")

    for path, found, best, single in chosen:
        row = {"path": path_label(path), "target_px": target_px,
               "single_kind": f"refit d{single.degree}", "single_terms": single.terms,
               "single_max_px": single.max_px, "single_p999_px": single.p999_px,
               "single_flops": single.flops, "single_ns": ns_of(path, "single"),
               "candidates": [{k: v for k, v in c.__dict__.items() if k != "system"}
                              for c in found]}
        if best is not None:
            row.update(kind=best.kind, degree=best.degree, pieces=best.pieces,
                       terms=best.terms, flops=best.flops, build_s=_build_seconds(found, best),
                       max_px=best.max_px, p999_px=best.p999_px, ns=ns_of(path, "best"))
        rows.append(row)
    return rows


def _scan_order(x: np.ndarray, cells: int = 256) -> np.ndarray:
    """``x`` in the order a renderer's pupil grid visits it (rows of y, then x)."""
    u = np.floor((x[:, :2] - x[:, :2].min(axis=0)) / np.ptp(x[:, :2], axis=0) * (cells - 1))
    return x[np.lexsort((u[:, 0], u[:, 1]))]


def hard_bench(lens, light, paths, target_px: float = 0.1, single_degrees=(9,),
               piece_degrees=(5, 7)) -> list[dict]:
    """Per path, in one build and run: the compiled per-light piecewise kernels (one
    piecewise unit each, rays in the pupil grid's scan order and in random order, and one
    of its pieces alone as a plain kernel on the same rays in scan order), the
    per-light single polynomial of the lowest degree within the target, and the refit single
    polynomials over the whole domain; ns/ray next to held-out max and p99.9."""
    from ..fitting.errormap import error_stats, sensor_errors_px
    from ..fitting.fitdata import light_direction
    from ..fitting.perlight import DEGREES
    from ..fitting.piecewise import fit_piecewise
    from ..passes.refit import refit
    from ..poly.transfer import ghost_system

    d = light_direction(lens, light)
    entries = []  # (path, label, system)
    for path in paths:
        for degree in piece_degrees:
            system, _ = fit_piecewise(lens, path, 550.0, degree, target_px, direction=d)
            entries.append((path, f"per-light pieces d{degree}", system))
        for degree in DEGREES:
            system, _ = fit_piecewise(lens, path, 550.0, degree, target_px, direction=d,
                                      max_pieces=1)
            data = heldout(lens, path, 550.0, light)
            if error_stats(sensor_errors_px(system, data, lens)).max_px <= target_px:
                break
        entries.append((path, f"per-light single d{degree}", system.pieces[0]))
        for degree in single_degrees:
            taylor = ghost_system(lens, path, degree, 550.0)
            entries.append((path, f"refit d{degree} (whole domain)",
                            refit(taylor, lens, samples=12 * max(taylor.terms_per_output))))
    named, inputs = {}, {}
    for i, (path, _, system) in enumerate(entries):
        x = np.asarray(heldout(lens, path, 550.0, light).inputs[:RAYS, :4])
        named[f"k{i}"], inputs[f"k{i}"] = system, _scan_order(x)
        if getattr(system, "pieces", None) is not None:
            named[f"k{i}_random"], inputs[f"k{i}_random"] = system, x
            named[f"k{i}_piece"], inputs[f"k{i}_piece"] = system.pieces[0], _scan_order(x)
    ns = time_kernels(named, inputs)
    rows = []
    for i, (path, label, system) in enumerate(entries):
        stats = error_stats(sensor_errors_px(system, heldout(lens, path, 550.0, light), lens))
        rows.append({"path": path_label(path), "kernel": label,
                     "pieces": getattr(system, "n_pieces", 1),
                     "terms": getattr(system, "terms_per_piece", None) or system.terms,
                     "ns": ns[f"k{i}"], "ns_random": ns.get(f"k{i}_random"),
                     "ns_piece": ns.get(f"k{i}_piece"),
                     "max_px": stats.max_px, "p999_px": stats.p999_px})
    return rows


def markdown(rows: list[dict]) -> str:
    head = ("| path | chosen | deg | pieces | terms | FP ops | ns/ray | max px | p99.9 px | "
            "build s | single poly | terms | ns/ray | max px | p99.9 px |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    lines = [head]
    for r in rows:
        if "kind" in r:
            chosen = (f"{r['kind']} | {r['degree']} | {r['pieces']} | {r['terms']} | "
                      f"{r['flops']} | {r['ns']:.2f} | {r['max_px']:.3g} | "
                      f"{r['p999_px']:.3g} | {r['build_s']:.1f}")
        else:
            chosen = "none within target | | | | | | | |"
        lines.append(f"| {r['path']} | {chosen} | {r['single_kind']} | {r['single_terms']} | "
                     f"{r['single_ns']:.2f} | {r['single_max_px']:.3g} | "
                     f"{r['single_p999_px']:.3g} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    from ..options import parse_float_list, parse_ghost_selection

    p = argparse.ArgumentParser(prog="python -m flaregen.bench.piecewise")
    p.add_argument("lens", nargs="?", default="double-gauss")
    p.add_argument("--light", default="6,3")
    p.add_argument("--ghosts", nargs="+", default=["all"])
    p.add_argument("--target-px", type=float, default=0.1)
    p.add_argument("--json", help="also write the rows as JSON, stamped with the machine")
    p.add_argument("--hard", action="store_true",
                   help="the piecewise kernels of the paths against single polynomials")
    args = p.parse_args(argv)
    lens = load_lens(args.lens)
    light = tuple(parse_float_list(args.light, "--light", count=2))
    paths = parse_ghost_selection(args.ghosts, lens)
    if args.hard:
        rows = hard_bench(lens, light, paths, args.target_px)
        if args.json:
            write_json(args.json, {"kind": "hard", "lens": lens.name, "light": list(light),
                                   "target_px": args.target_px, "rows": rows},
                       ["python", "-m", "flaregen.bench.piecewise", *sys.argv[1:]])
        print("| path | kernel | pieces | terms | ns/ray (scan order) | ns/ray (random) | "
              "ns/ray (one piece alone) | max px | p99.9 px |\n"
              "|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            rnd, one = ("" if r[k] is None else f"{r[k]:.2f}" for k in ("ns_random", "ns_piece"))
            print(f"| {r['path']} | {r['kernel']} | {r['pieces']} | {r['terms']} | "
                  f"{r['ns']:.2f} | {rnd} | {one} | {r['max_px']:.3g} | {r['p999_px']:.3g} |")
        return 0
    rows = path_rows(lens, light, paths, args.target_px,
                     progress=lambda t: print(t, file=sys.stderr, flush=True))
    if args.json:
        write_json(args.json, {"kind": "paths", "lens": lens.name, "light": list(light),
                               "target_px": args.target_px, "rows": rows},
                   ["python", "-m", "flaregen.bench.piecewise", *sys.argv[1:]])
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
