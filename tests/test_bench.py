"""The benchmark on a tiny system: its structure and the consistency of what it reports."""

from __future__ import annotations

import json

import pytest

import flaregen as fg
from flaregen.bench.kernels import FORMS, run_bench
from flaregen.cli import main
from flaregen.poly import PolySystem, ghost_system

TINY = PolySystem.from_terms(("a", "b", "c"), {
    "f": [(1.0, (0, 0, 0)), (0.5, (1, 1, 0)), (-2.0, (0, 0, 2))],
    "g": [(3.0, (1, 0, 1)), (0.25, (2, 0, 0))],
})


def test_bench_report_is_consistent():
    doublet = fg.load_lens("doublet")
    systems = [("tiny", TINY, None), ("ghost3", ghost_system(doublet, (2, 0), 3), doublet)]
    report = run_bench(systems, threads=(1, 2), rays=4096, repeats=3)
    assert len(report.rows) == 2 * len(FORMS) * 2
    peak = report.machine["fma_peak_gfma_per_s_per_core"]
    assert peak > 0
    by_key = {(r.system, r.form, r.threads): r for r in report.rows}
    for r in report.rows:
        assert r.rays_per_s == pytest.approx(1e9 / r.ns_per_ray)
        table = by_key[(r.system, "table", r.threads)]
        assert r.speedup_vs_table == pytest.approx(table.ns_per_ray / r.ns_per_ray)
        assert r.speedup_vs_numpy == pytest.approx(r.numpy_ns_per_ray / r.ns_per_ray)
        ops = r.muls + r.adds + r.fmas
        assert r.fma_peak_fraction == pytest.approx(ops / r.ns_per_ray / (peak * r.threads))
        assert r.compile_s > 0 and r.scalar_ns_per_ray > 0  # a fresh session cache
        if r.system == "tiny":
            assert r.terms == 5 and r.max_error_px is None
        else:
            assert r.terms == systems[1][1].terms and r.max_error_px >= 0


def test_bench_command_writes_json(tmp_path, capsys):
    out = tmp_path / "bench.json"
    code = main(["bench", "doublet", "--degree", "3", "--forms", "table,horner", "--threads",
                 "1", "--rays", "2048", "--repeats", "2", "--no-sweep", "--no-dense",
                 "--json", str(out), "--quiet"])
    assert code == 0
    data = json.loads(out.read_text())
    keys = {"ns_per_ray", "speedup_vs_table", "speedup_vs_numpy", "fma_peak_fraction",
            "max_error_px", "terms", "compile_s", "form", "degree"}
    assert len(data["rows"]) == 2 and all(keys <= set(row) for row in data["rows"])
    assert "horner" in capsys.readouterr().out
    stamp = data["stamp"]  # every measurement file says where and when it was measured
    assert {"cpu", "cores", "flags", "os"} <= set(stamp["machine"])
    assert stamp["flaregen"] == fg.__version__ and len(stamp["date"]) == 10
    assert stamp["command"][:2] == ["flaregen", "bench"]


def test_report_command_writes_stamped_json(tmp_path, capsys):
    out = tmp_path / "report.json"
    code = main(["report", "refit", "doublet", "--degree", "1", "--ghosts", "primary",
                 "--samples", "200", "--json", str(out), "--quiet"])
    assert code == 0
    data = json.loads(out.read_text())
    assert data["table"] == "refit" and data["rows"][0]["path"] == "primary"
    assert data["stamp"]["machine"]["cores"] >= 1


def test_rounds_run_every_candidate_once_per_round_in_shuffled_orders():
    from flaregen.rounds import interleaved

    calls: list[str] = []

    def candidate(key: str, value: float):
        def run() -> float:
            calls.append(key)
            return value
        return run

    values = {"a": 1.0, "b": 2.0, "c": 3.0, "d": 4.0}
    spreads = interleaved({k: candidate(k, v) for k, v in values.items()}, rounds=9, seed=3)
    rounds = [calls[i:i + 4] for i in range(0, len(calls), 4)]
    assert len(rounds) == 9 and all(sorted(r) == list(values) for r in rounds)
    assert len({tuple(r) for r in rounds}) > 1  # the order changes from round to round
    assert {k: s.median for k, s in spreads.items()} == values
    assert all(s.runs == 9 and s.q1 <= s.median <= s.q3 for s in spreads.values())


def test_bench_rows_carry_spreads_and_numba_of_the_same_form():
    doublet = fg.load_lens("doublet")
    ghost = ghost_system(doublet, (2, 0), 3)
    report = run_bench([("ghost3", ghost, doublet)], forms=("monomial", "horner", "invariant"),
                       rays=2048, repeats=3)
    for r in report.rows:
        assert r.ns_per_ray_q1 <= r.ns_per_ray <= r.ns_per_ray_q3
        if r.numba_ns_per_ray is not None:
            assert r.numba_q1 <= r.numba_ns_per_ray <= r.numba_q3
            assert (r.numba_form_ns_per_ray is not None) == (r.form in ("horner", "invariant"))
    invariant = next(r for r in report.rows if r.form == "invariant")
    assert invariant.fmas + invariant.muls < 0.6 * ghost.terms  # its own cost, not Horner's


def test_cli_costs_splits_a_probed_run():
    from flaregen.bench.cli_costs import PARTS, _medians, _split, report

    probe = {"import": 0.2, "main": 1.5, "t_import": 10.2, "t_end": 11.7,
             "spans": {"render": [[10.3, 11.2, 0.3, 1.9]], "native": [[10.4, 11.1, 0.4, 1.8]],
                       "files": [[11.2, 11.6, 1.9, 2.3]], "exr": [[11.21, 11.55, 0, 0]],
                       "tone_map": [[11.22, 11.3, 0, 0]], "png": [[11.3, 11.4, 0, 0]]},
             "stats": {"setup_seconds": 0.1, "native_seconds": 0.7, "kernel_seconds": 0.2,
                       "raster_seconds": 1.0}}
    run = {"wall": 1.8, "cpu": 2.0, "probe": probe}
    parts = _split(run)
    assert parts["start_exit"] == pytest.approx(0.1) and parts["parse"] == pytest.approx(0.1)
    assert parts["assemble"] == pytest.approx(0.1) and parts["files"] == pytest.approx(0.4)
    assert parts["rest"] == pytest.approx(0.1) and parts["native_thread"] == pytest.approx(1.2)
    assert sum(parts[k] for k in PARTS if k not in ("exr", "tone_map", "png")) == \
        pytest.approx(run["wall"])
    run["parts"] = parts
    result = {"plain": [run], "probed": [run]}
    assert parts["native_cpu"] == pytest.approx(1.4)
    assert _medians(result)["fixed_wall"] == pytest.approx(1.1)
    assert _medians(result)["fixed_cpu"] == pytest.approx(0.6)
    assert "fixed CPU" in report({"/x/venv/bin/python": result})
