"""The benchmark's FMA peak loop in the built core: register-resident chains, no stack."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from flaregen import _core

OBJDUMP = shutil.which("objdump")


def _loops(text: str) -> list[list[str]]:
    """The instructions of every backward-jumping loop of a disassembly."""
    rows = [line.split("\t") for line in text.splitlines() if re.match(r"\s+[0-9a-f]+:\t", line)]
    address = [int(r[0].strip().rstrip(":"), 16) for r in rows]
    loops = []
    for i, row in enumerate(rows):
        jump = re.match(r"j\w+\s+([0-9a-f]+)", row[-1].strip())
        if jump and int(jump.group(1), 16) < address[i]:
            start = address.index(int(jump.group(1), 16))
            loops.append([r[-1].strip() for r in rows[start:i + 1]])
    return loops


@pytest.mark.skipif(OBJDUMP is None, reason="objdump is not installed")
def test_the_timed_fma_loop_keeps_its_chains_in_registers():
    lib = _core.KernelLibrary
    if lib.peak_lanes == 1:
        pytest.skip("the core was built without AVX2+FMA or AVX-512")
    text = subprocess.run([OBJDUMP, "-d", "--no-show-raw-insn", "-j", "fg_peak",
                           _core.__file__], capture_output=True, text=True, check=True).stdout
    fma_loops = [loop for loop in _loops(text) if any("vfmadd" in i for i in loop)]
    assert fma_loops, "no FMA loop in the core's fg_peak section"
    for loop in fma_loops:
        fmas = [i for i in loop if "vfmadd" in i]
        assert len(fmas) % lib.peak_chains == 0
        assert not [i for i in loop if re.search(r"%[re]sp|%rbp", i)], loop
        accumulators = {i.rsplit(",", 1)[1] for i in fmas}
        assert len(accumulators) == lib.peak_chains
    # two constants beside the chains: they fit the target's vector registers
    assert lib.peak_chains + 2 <= (32 if lib.peak_lanes == 16 else 16)
