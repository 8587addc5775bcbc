"""A warm ``flaregen render``'s fixed costs, side by side for several installs.

``python -m flaregen.bench.cli_costs PYTHON [PYTHON ...]`` takes the interpreters of the
installs to compare (e.g. a venv of an older checkout and this one) and runs ``flaregen
render`` (the default scene, no options) with each, alternating, each run in a new empty
folder, after one warm-up run per install (kernels built, tables cached, ``.pyc`` files
written: ``PYTHONDONTWRITEBYTECODE`` is dropped from the runs' environment, as users have
``.pyc`` files). Every run is made twice, as the plain console command (its wall and CPU
seconds, measured from outside) and under a probe (:data:`PROBE`) that splits its wall time
(and takes the process's CPU seconds during the native render, so that the fixed CPU cost
is the rest; the render's own thread-seconds are wall time in its threads):
the interpreter's start and exit, importing the code a render needs, parsing the command
line, the setup (lens, kernels, tables, plan), the native render, the rest of
``render_scene`` (starbursts, assembly), the files (EXR and PNG, with the EXR write, the tone
map and the PNG write on their own; the EXR may be written while the PNG is made) and the
rest. It prints the medians per install and part and, with ``--json``, writes every run.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["PROBE", "cli_costs", "main"]

# Run with ``python -c PROBE OUT.json ARGS...`` by any install's interpreter (so it imports
# nothing of this one): times ``flaregen ARGS`` in-process, by the functions of every
# version's render path, wrapped where their modules and every importer hold them.
PROBE = r'''
import importlib, importlib.util, json, sys, time
t0 = time.perf_counter()
import flaregen.cli
MODULES = ("flaregen.commands.render_commands", "flaregen.render.driver",
           "flaregen.render.images", "flaregen.render.output")
for name in MODULES:
    if importlib.util.find_spec(name) is not None:
        importlib.import_module(name)
t_import = time.perf_counter()
spans, stats, inside = {}, {}, set()
TARGETS = {"render_scene": "render", "run_native": "native", "save_render": "files",
           "write_exr_layers": "exr", "write_exr": "exr", "tone_map": "tone_map",
           "write_png": "png"}

def timed(label, f):
    def wrapper(*args, **kwargs):
        if label in inside:  # (write_exr calling write_exr_layers: one span)
            return f(*args, **kwargs)
        inside.add(label)
        start, cpu = time.perf_counter(), time.process_time()
        try:
            result = f(*args, **kwargs)
        finally:
            spans.setdefault(label, []).append((start, time.perf_counter(), cpu,
                                                time.process_time()))
            inside.discard(label)
        if label == "render":
            stats.update((k, v) for k, v in result.stats.items() if isinstance(v, (int, float)))
        return result
    return wrapper

flaregen_modules = [m for n, m in list(sys.modules.items()) if n.startswith("flaregen") and m]
wrapped = {}
for module in flaregen_modules:
    for name, label in TARGETS.items():
        f = getattr(module, name, None)
        if callable(f) and getattr(f, "__module__", None) == module.__name__:
            wrapped[f] = timed(label, f)
for module in flaregen_modules:
    for name in TARGETS:
        f = getattr(module, name, None)
        if f in wrapped:
            setattr(module, name, wrapped[f])
status = flaregen.cli.main(sys.argv[2:])
t_end = time.perf_counter()
with open(sys.argv[1], "w") as f:
    json.dump({"status": status, "import": t_import - t0, "main": t_end - t_import,
               "t_import": t_import, "t_end": t_end, "spans": spans, "stats": stats}, f)
sys.exit(status)
'''

# thread-seconds of the native render's parts (those an install reports)
NATIVE_PARTS = ("prepass_seconds", "kernel_seconds", "tree_seconds", "raster_seconds",
                "accumulate_seconds")
PARTS = ("start_exit", "import", "parse", "setup", "native", "assemble", "files", "exr",
         "tone_map", "png", "rest")


def _environment() -> dict:
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def _timed_run(argv: list[str], env: dict) -> dict:
    """Wall and CPU seconds (user + system, of the process and its children) of ``argv``
    run in a new empty folder."""
    with tempfile.TemporaryDirectory(prefix="flaregen-cli-costs-") as folder:
        before = os.times()
        start = time.perf_counter()
        done = subprocess.run(argv, cwd=folder, env=env, capture_output=True, text=True,
                              check=False)
        wall = time.perf_counter() - start
        after = os.times()
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)} failed ({done.returncode}): "
                               f"{done.stderr.strip()[-500:]}")
        report = Path(folder, "probe.json")
        probe = json.loads(report.read_text()) if report.is_file() else None
    cpu = (after.children_user - before.children_user
           + after.children_system - before.children_system)
    return {"wall": wall, "cpu": cpu, "probe": probe}


def _split(run: dict) -> dict:
    """A probed run's wall seconds per part (see the module docstring)."""
    p = run["probe"]
    spans, stats = p["spans"], p["stats"]

    def total(label: str, cpu: bool = False) -> float:
        return sum(span[3] - span[2] if cpu else span[1] - span[0]
                   for span in spans.get(label, []))

    (r0, r1, _, _), = spans["render"]
    setup, native = stats.get("setup_seconds", 0.0), stats.get("native_seconds", 0.0)
    files = total("files") or p["t_end"] - r1  # without save_render: all after the render
    parts = {"start_exit": run["wall"] - (p["import"] + p["main"]), "import": p["import"],
             "parse": r0 - p["t_import"], "setup": setup, "native": native,
             "assemble": (r1 - r0) - setup - native, "files": files, "exr": total("exr"),
             "tone_map": total("tone_map"), "png": total("png")}
    parts["rest"] = run["wall"] - sum(parts[k] for k in ("start_exit", "import", "parse",
                                                         "setup", "native", "assemble",
                                                         "files"))
    parts["native_thread"] = sum(stats.get(k, 0.0) for k in NATIVE_PARTS)
    parts["native_cpu"] = total("native", cpu=True)  # the process's, all threads
    return parts


def cli_costs(pythons: list[str], runs: int = 5, args: tuple[str, ...] = (),
              say=None) -> dict:
    """Per interpreter of ``pythons``: its plain and probed runs of ``flaregen render ARGS``
    (see the module docstring)."""
    say = say or (lambda text: None)
    env = _environment()
    results: dict = {py: {"plain": [], "probed": []} for py in pythons}
    for py in pythons:
        say(f"warm-up: {py}")
        _timed_run([py, "-m", "flaregen.cli", "render", *args], env)
    for i in range(runs):
        for py in pythons:
            say(f"run {i + 1}/{runs}: {py}")
            results[py]["plain"].append(_timed_run([py, "-m", "flaregen.cli", "render",
                                                    *args], env))
            probed = _timed_run([py, "-c", PROBE, "probe.json", "render", *args], env)
            probed["parts"] = _split(probed)
            results[py]["probed"].append(probed)
    return results


def _medians(result: dict) -> dict:
    plain, probed = result["plain"], result["probed"]
    med = {"wall": statistics.median(r["wall"] for r in plain),
           "cpu": statistics.median(r["cpu"] for r in plain)}
    for part in (*PARTS, "native_thread", "native_cpu"):
        med[part] = statistics.median(r["parts"][part] for r in probed)
    med["fixed_wall"] = statistics.median(
        r["wall"] - r["parts"]["native"] for r in probed)
    med["fixed_cpu"] = statistics.median(
        r["cpu"] - r["parts"]["native_cpu"] for r in probed)
    return med


def report(results: dict) -> str:
    """The medians per install (columns) and part (rows), in seconds."""
    names = list(results)
    meds = {py: _medians(results[py]) for py in names}
    rows = [("wall (plain run)", "wall"), ("CPU (plain run)", "cpu"),
            ("fixed wall (probed: wall - native)", "fixed_wall"),
            ("fixed CPU (probed: CPU - native CPU)", "fixed_cpu"),
            *((f"  {part}", part) for part in PARTS), ("  native CPU (all threads)", "native_cpu"),
            ("  native thread-s (its stats)", "native_thread")]
    width = max(len(label) for label, _ in rows)
    head = " ".join(f"{Path(py).parent.parent.name or py:>14}" for py in names)
    lines = [f"{'seconds (median of ' + str(len(results[names[0]]['plain'])) + ')':<{width}} "
             f"{head}"]
    for label, key in rows:
        lines.append(f"{label:<{width}} " + " ".join(f"{meds[py][key]:14.3f}" for py in names))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flaregen.bench.cli_costs",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("pythons", nargs="+", help="the interpreters of the installs")
    parser.add_argument("--runs", type=int, default=5, help="runs per install (default 5)")
    parser.add_argument("--json", help="write every run to this file")
    parser.add_argument("--quiet", action="store_true")
    args, render_args = parser.parse_known_args(argv)
    say = None if args.quiet else (lambda text: print(f"cli_costs: {text}", file=sys.stderr))
    results = cli_costs(args.pythons, args.runs, tuple(render_args), say)
    print(report(results))
    if args.json:
        from .machine import write_json

        write_json(args.json, {"runs": args.runs, "results": results}, command=sys.argv)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
