"""Kernels for CPUs this machine is not: instruction counts and llvm-mca throughput per ray.

Takes a lens (default the doublet), its bench ghost (the brightest 2-bounce ghost at 550 nm,
as ``flaregen bench``), degrees, forms and target CPUs; :func:`target_rows` compiles each
form's unit for each target with the build's flags (``-march=<target>`` in place of
``-march=native``) to assembly, takes the straight-line body of one block of rays (a
function calling the unit's ``body`` on one vector of rays, so the batch loop's own
bookkeeping is left out), counts its instructions and FMAs and runs ``llvm-mca`` on it:
the block's reciprocal throughput in cycles, divided by the rays a block holds, is the
cycles per ray that target's scheduling model predicts.

The throughput is llvm-mca's resource bound (``Block RThroughput``: the busiest pipe's
cycles per block, dependencies aside). GCC 12 and LLVM 14 know no Zen 4: ``znver4`` is
compiled as Zen 3 with Zen 4's AVX-512 subset, and modelled as two 256-bit FMA pipes that
execute each 512-bit operation in two halves (as Zen 4 does): the block with every zmm
register read as a ymm one (numbered modulo 16, harmless to a resource bound) and memory
broadcasts as loads, through the Zen 2 model (LLVM 14's Zen 3 model issues one FMA per cycle,
where Zen 3 and 4 issue two), times two. Run it as ``python -m flaregen.bench.targets
[--json FILE]``.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

from ..build.compiler import DEFAULT_FLAGS, NATIVE_FLAGS, find_compiler
from ..codegen import generate
from ..errors import FlaregenError, OptionError
from ..lens import load_lens
from ..poly.transfer import ghost_system
from ..resources import runtime_dir
from .machine import write_json

__all__ = ["TARGETS", "TargetRow", "block_assembly", "main", "mca_throughput", "target_rows"]

_AVX512 = ("-mavx512f", "-mavx512cd", "-mavx512bw", "-mavx512dq", "-mavx512vl")
# name -> (compiler flags, llvm-mca -mcpu, "halves" to model zmm ops as two ymm ones,
# throughput factor, float lanes)
TARGETS = {
    "skylake-avx512": (("-march=skylake-avx512", "-mprefer-vector-width=512"),
                       "skylake-avx512", "", 1.0, 16),
    "znver4": (("-march=znver3", *_AVX512, "-mprefer-vector-width=512"), "znver2", "halves",
               2.0, 16),
    "znver2": (("-march=znver2",), "znver2", "", 1.0, 8),
}
FORMS = ("horner", "invariant", "monomial")
DEGREES = (3, 5, 7)
_HARNESS = """
#if FG_BROADCAST_ONCE
typedef fg_vec fg_mca_coef;
#else
typedef {ctype} fg_mca_coef;
#endif
extern "C" __attribute__((noinline, visibility("default")))
void fg_mca_block(const fg_vec* __restrict in, fg_vec* __restrict out,
                  const fg_mca_coef* __restrict C) {{
    body(in, out, C);
}}
"""
_FMA = re.compile(r"^v?f(n)?m(add|sub)")


@dataclass(frozen=True)
class TargetRow:
    target: str
    degree: int
    form: str
    instructions: int   # in one block of ``lanes`` rays
    fmas: int
    lanes: int
    block_cycles: float  # llvm-mca block reciprocal throughput (times the factor)
    cycles_per_ray: float


def _flags(target: str) -> list[str]:
    chosen = [f for f in DEFAULT_FLAGS if f not in NATIVE_FLAGS]
    return [*chosen, *TARGETS[target][0]]


def block_assembly(unit_text: str, ctype: str, target: str, work: Path) -> list[str]:
    """The instructions of ``fg_mca_block`` for ``target``: the unit's body on one block."""
    source = work / "unit_mca.cpp"
    source.write_text(unit_text + _HARNESS.format(ctype=ctype))
    out = work / "unit_mca.s"
    cmd = [*find_compiler().argv, *_flags(target), f"-I{runtime_dir()}", "-S", str(source),
           "-o", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise FlaregenError(f"compiling for {target} failed: {' '.join(cmd)}\n"
                            f"{done.stderr[-2000:]}")
    lines, inside = [], False
    for raw in out.read_text().splitlines():
        line = raw.split("#", 1)[0].strip()
        if line == "fg_mca_block:":
            inside = True
            continue
        if not inside or not line or line.startswith(".") or line.endswith(":"):
            continue
        if line.split()[0] in ("ret", "endbr64"):
            if line.split()[0] == "ret":
                break
            continue
        lines.append(line)
    return lines


def mca_throughput(instructions: list[str], target: str) -> float:
    """llvm-mca's block reciprocal throughput (cycles) of ``instructions`` on ``target``."""
    mca = shutil.which("llvm-mca")
    if mca is None:
        raise FlaregenError("llvm-mca not found: install LLVM (e.g. apt-get install llvm)")
    _, cpu, halves, _, _ = TARGETS[target]
    if halves:
        instructions = [_as_halves(i) for i in instructions]
    cmd = [mca, f"-mcpu={cpu}", "-iterations=200"]
    done = subprocess.run(cmd, input="\n".join(instructions) + "\n", capture_output=True,
                          text=True)
    found = re.search(r"Block RThroughput:\s*([0-9.]+)", done.stdout)
    if done.returncode != 0 or found is None:
        raise FlaregenError(f"llvm-mca failed for {target}: {done.stderr[-1000:]}")
    return float(found.group(1))


def _as_halves(instruction: str) -> str:
    """A 512-bit instruction as its 256-bit counterpart (registers modulo 16, a memory
    broadcast as a plain load)."""
    text = re.sub(r"\{1to\d+\}", "", instruction)
    return re.sub(r"%zmm(\d+)", lambda m: f"%ymm{int(m.group(1)) % 16}",
                  re.sub(r"%ymm(\d+)", lambda m: f"%ymm{int(m.group(1)) % 16}", text))


def target_rows(lens_name: str = "doublet", degrees=DEGREES, forms=FORMS,
                targets=tuple(TARGETS), say=None) -> list[TargetRow]:
    """Per target, degree and form: one block's instructions and llvm-mca cycles per ray."""
    from .kernels import brightest_ghost

    for t in targets:
        if t not in TARGETS:
            raise OptionError(f"unknown target {t!r}; accepted: {', '.join(TARGETS)}")
    lens = load_lens(lens_name)
    ghost = brightest_ghost(lens)
    rows = []
    with tempfile.TemporaryDirectory(prefix="flaregen-mca-") as tmp:
        work = Path(tmp)
        for degree in degrees:
            system = ghost_system(lens, ghost, degree)
            for form in forms:
                sources = generate({"k": system}, form=form)
                (unit,) = sources.units
                text = sources.text(f"{unit.name}.cpp")
                for target in targets:
                    if say is not None:
                        say(f"degree {degree} {form} {target}")
                    asm = block_assembly(text, "float", target, work)
                    factor, lanes = TARGETS[target][3], TARGETS[target][4]
                    cycles = mca_throughput(asm, target) * factor
                    rows.append(TargetRow(target, degree, form, len(asm),
                                          sum(bool(_FMA.match(i.split()[0])) for i in asm),
                                          lanes, cycles, cycles / lanes))
    return rows


def _table(rows: list[TargetRow]) -> str:
    """Markdown: per degree and form, instructions and FMAs of a block and cycles per ray
    on each target."""
    targets = list(dict.fromkeys(r.target for r in rows))
    cells = {(r.degree, r.form, r.target): r for r in rows}
    head = ("| degree | form | " + " | ".join(f"{t} instr. / FMAs" for t in targets) + " | "
            + " | ".join(f"{t} cycles / ray" for t in targets) + " |")
    out = [head, "|---:|---|" + "---:|" * (2 * len(targets))]
    for degree, form in dict.fromkeys((r.degree, r.form) for r in rows):
        row = [cells[degree, form, t] for t in targets]
        out.append(f"| {degree} | {form} | "
                   + " | ".join(f"{r.instructions} / {r.fmas}" for r in row) + " | "
                   + " | ".join(f"{r.cycles_per_ray:.2f}" for r in row) + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m flaregen.bench.targets",
                                description="instruction counts and llvm-mca cycles per ray "
                                            "of the bench ghost's kernels for other CPUs")
    p.add_argument("lens", nargs="?", default="doublet")
    p.add_argument("--json", default=None, help="also write the rows to this JSON file")
    args = p.parse_args(argv)
    rows = target_rows(args.lens, say=lambda text: print(text, file=sys.stderr))
    print(_table(rows))
    if args.json:
        mca = subprocess.run(["llvm-mca", "--version"], capture_output=True, text=True).stdout
        write_json(args.json, {"compiler": find_compiler().version,
                               "llvm_mca": next((ln.strip() for ln in mca.splitlines()
                                                 if "version" in ln), None),
                               "rows": [asdict(r) for r in rows]},
                   command=["python", "-m", "flaregen.bench.targets",
                            *(sys.argv[1:] if argv is None else argv)])
    return 0


if __name__ == "__main__":
    sys.exit(main())
