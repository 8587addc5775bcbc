"""Benchmarks and measurement reports: everything that measures flaregen, in one place.

The last stage of the pipeline: it may import every other stage and none imports it. One job
per module:

- :mod:`.kernels`: the generated forms' speed and fidelity against the baselines
  (``flaregen bench``), with :mod:`.baselines` (NumPy, numba, the exact tracer),
  :mod:`.sweep` (the pruning sweep) and :mod:`.timing` (shared timing helpers);
- :mod:`.render`: raster against splat at equal noise, and the exact render beside the
  polynomial one (``flaregen bench --render``);
- :mod:`.builds`: cold and warm ``flaregen render`` processes with the compiler's CPU
  seconds (``flaregen bench --build``);
- :mod:`.cli_costs`: a warm ``flaregen render``'s fixed costs split by part, side by side
  for several installs (``python -m flaregen.bench.cli_costs PYTHON ...``);
- :mod:`.piecewise`: per path the cheapest kernel within a target, timed
  (``python -m flaregen.bench.piecewise``);
- :mod:`.targets`: the bench ghost's kernels compiled for other CPUs, their instructions
  and llvm-mca cycles per ray (``python -m flaregen.bench.targets``);
- :mod:`.accuracy` and :mod:`.coating`: the tables of ``flaregen report``;
- :mod:`.sequence`: a shot on a local Dask cluster against a loop
  (``flaregen bench-sequence``);
- :mod:`.machine`: the stamp (machine, date, version) every JSON file of these carries.
"""
