"""One schema of the render plan: the committed C++ check is generated from it, and for every
field a value out of range is refused by the Python check and by the core with one message."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from flaregen.errors import OptionError
from flaregen.render import PointLight
from flaregen.render import plan_schema as schema
from flaregen.render.driver import prepare_render
from flaregen.render.plan_cpp import HEADER, REGENERATE, header_text
from flaregen.resources import runtime_dir


@pytest.fixture(scope="module")
def prepared(doublet):
    p = prepare_render(doublet, PointLight(2, 1), width=64, height=36, wavelengths=2)
    assert p.plan.reflectance is not None  # a job's reflect_rows has a range to leave
    return p


def _shapes(p):
    return [(k.n_inputs, k.n_outputs) for k in p.module.kernels]


def test_committed_header_is_generated_from_the_schema():
    committed = (runtime_dir() / HEADER).read_bytes()
    assert committed == header_text().encode(), f"stale cpp_runtime/{HEADER}: {REGENERATE}"


def test_schema_bounds_and_counts_name_what_the_row_has_read():
    for table, columns in (("config", schema.CONFIG), *schema.TABLES.items()):
        seen = {}
        for c in columns:
            for name in c.refs:
                # a quantity of the plan, or a column checked earlier in the row: never both
                assert (name in schema.QUANTITIES) != (name in seen), (table, c.path, name)
            if c.count:
                counter, factor = c.count
                spans = seen[counter].accept.spans
                assert spans[0][0] == 0 and spans[-1][1] * factor <= c.shape, (table, c.path)
            seen[c.path] = c


def test_accepted_ranges_read_as_the_rule():
    assert str(schema.BLADES) == "0 (round) or 3..64"
    cols = {c.path: c for c in schema.TABLES["jobs"]}
    assert str(cols["jac"].accept) == "-1 or 0..n_outputs - 4"
    assert str(cols["method"].accept) == "0 (splat) or 1 (raster)"
    assert str(cols["n_inputs"].accept) == "4 or 5"
    assert str(schema.TABLES["emitters"][0].accept) == "in (-1, 1)"
    for ok in (0, 3, 6, 64, np.int32(5)):
        assert schema.check_blades(ok) == int(ok)
    for bad in (1, 2, -1, 65, 2.5, True, "6"):
        with pytest.raises(OptionError, match=r"blades must be 0 \(round\) or 3\.\.64, got"):
            schema.check_blades(bad)


def _quantities(p) -> dict:
    plan = p.plan
    return {"n_kernels": len(p.module.kernels), "n_jobs": len(plan.jobs),
            "n_emitters": len(plan.emitters), "n_groups": int(plan.emitters["group"].max()) + 1,
            "n_lambda": plan.rgb.shape[0], "n_paths": plan.n_paths, "n_layers": plan.n_layers,
            "n_reflect_rows": plan.reflectance.shape[0]}


def _outside(accept, resolve):
    """A value just outside ``accept``: above its last span, below its first, or not finite."""
    if isinstance(accept, schema.Reals):
        return float("inf") if accept.low is None else accept.low - 0.5
    lo, hi = accept.spans[0][0], accept.spans[-1][1]
    if hi is None:
        return lo - 1
    return hi + 1 if isinstance(hi, int) else resolve(hi.name) + hi.offset + 1


def _config_case(p, column):
    parts = column.path.split(".")
    value = _outside(column.accept, lambda name: _quantities(p)[name])
    if column.dtype == "f8":
        value = float(value)
    if len(parts) == 1:
        return dataclasses.replace(p.plan, **{parts[0]: value}), column.path, value
    sub = dataclasses.replace(getattr(p.plan, parts[0]), **{parts[1]: value})
    return dataclasses.replace(p.plan, **{parts[0]: sub}), column.path, value


def _table_case(p, table, column):
    rows = getattr(p.plan, table).copy()
    row = rows[0]
    name = f"{table}[0].{column.path}"
    if column.count:
        # one counted unit, every counted element valid but the last
        counter, factor = column.count
        row[counter] = 1
        for c in schema.TABLES[table]:
            if c.count and c.count[0] == counter:
                row[c.path][:] = 1.0 if c.dtype == "f8" else 0
        index = factor - 1
        name += f"[{index}]"
    value = _outside(column.accept, lambda ref: row[ref] if ref in rows.dtype.names
                     else _quantities(p)[ref])
    if column.count:
        row[column.path][index] = value
    else:
        row[column.path] = value
    return dataclasses.replace(p.plan, **{table: rows}), name, value


CASES = [("config", c) for c in schema.CONFIG] + [
    (table, c) for table, columns in schema.TABLES.items() for c in columns if c.accept]


def _native_message(p, plan) -> str:
    with pytest.raises(ValueError) as native:
        p.module.native.render(plan.config(), plan.jobs, plan.emitters, plan.probes,
                               plan.spectra, plan.rgb, None, None, plan.reflectance,
                               plan.texture)
    return str(native.value)


@pytest.mark.parametrize("table,column", CASES,
                         ids=[f"{t}.{c.path}" for t, c in CASES])
def test_each_field_out_of_range_is_refused_alike_by_python_and_the_core(prepared, table,
                                                                          column):
    p = prepared
    p.plan.check(_shapes(p))
    if table == "config":
        bad, name, value = _config_case(p, column)
    else:
        bad, name, value = _table_case(p, table, column)
    with pytest.raises(OptionError) as python:
        bad.check(_shapes(p))
    text = str(int(value)) if column.dtype != "f8" else f"{float(value):.17g}"
    assert str(python.value) == f"render plan: {name} must be {column.accept}, got {text}"
    assert _native_message(p, bad) == str(python.value)


@pytest.mark.parametrize("mutate,message", [
    (lambda p: dataclasses.replace(p, iris=dataclasses.replace(p.iris, blades=2)),
     "iris.blades must be 0 (round) or 3..64, got 2"),
    (lambda p: dataclasses.replace(p, grid=dataclasses.replace(p.grid, pixel_mm=float("nan"))),
     "grid.pixel_mm must be finite and > 0, got nan"),
    (lambda p: dataclasses.replace(p, seed=2**63),
     "seed must be 0..9223372036854775807, got 9223372036854775808"),
    (lambda p: dataclasses.replace(p, raster=dataclasses.replace(p.raster, max_bend_px=-0.1)),
     "raster.max_bend_px must be finite and > 0, got -0.10000000000000001"),
    (lambda p: dataclasses.replace(p, prepass=dataclasses.replace(p.prepass, coarse=128,
                                                                  fine=32)),
     "prepass.coarse * prepass.fine must be <= 2048, got 4096"),
    (lambda p: _with(p, "emitters", dx=0.8, dy=0.6),
     "emitters[0]: dx^2 + dy^2 must be < 1, got dx 0.80000000000000004, dy 0.59999999999999998"),
    (lambda p: _with(p, "jobs", n_outputs=9),
     "jobs[0]: 4 inputs / 9 outputs differ from kernel 0's 4 / 8"),
    (lambda p: _with(p, "jobs", n_stops=2, stop_cols=[0, 1, 2, 8] + [0] * 12),
     "jobs[0].stop_cols[3] must be 0..n_outputs - 1, got 8"),
])
def test_messages_name_field_rule_and_value(prepared, mutate, message):
    bad = mutate(prepared.plan)
    with pytest.raises(OptionError) as python:
        bad.check(_shapes(prepared))
    assert str(python.value) == f"render plan: {message}"
    assert _native_message(prepared, bad) == str(python.value)


def _with(plan, table: str, **values):
    rows = getattr(plan, table).copy()
    for name, value in values.items():
        rows[0][name] = value
    return dataclasses.replace(plan, **{table: rows})


def test_the_first_fault_is_the_same_in_python_and_the_core(prepared):
    """Several faults at once: both checks refuse the same one first (fields row by row)."""
    p, rng = prepared, np.random.default_rng(30)
    cases = [c for c in CASES if c[0] != "config"]
    refused = 0
    for _ in range(40):
        jobs, emitters, probes = p.plan.jobs.copy(), p.plan.emitters.copy(), p.plan.probes.copy()
        arrays = {"jobs": jobs, "emitters": emitters, "probes": probes}
        for i in rng.choice(len(cases), size=3, replace=False):
            table, column = cases[i]
            rows = arrays[table]
            r = rng.integers(len(rows))
            if column.shape:
                continue
            rows[r][column.path] = rng.choice([-2, -1, 0, 5, 9, 40, 300])
        jobs["kernel"] = np.abs(jobs["kernel"])  # no exact tracer is given: no kernel -1
        bad = dataclasses.replace(p.plan, jobs=jobs, emitters=emitters, probes=probes)
        try:
            bad.check(_shapes(p))
        except OptionError as exc:
            assert _native_message(p, bad) == str(exc)
            refused += 1
    assert refused > 30
