"""Build a module in a separate process, for the cache tests in tests/test_build.py.

Usage: ``python worker.py REQUEST.json``; the request holds ``cache_dir`` and ``files``
([name, text] pairs). Prints one JSON line: the key, ``from_cache``, ``build_seconds`` and the
``affine_f32`` kernel's outputs for the rays ``[[1, 2], [3, 4]]``.
"""

from __future__ import annotations

import json
import sys

from flaregen.build import build
from flaregen.codegen.sources import GeneratedSources


def main() -> None:
    with open(sys.argv[1]) as handle:
        request = json.load(handle)
    sources = GeneratedSources(tuple((name, text) for name, text in request["files"]))
    module = build(sources, cache_dir=request["cache_dir"])
    values = module.evaluate("affine_f32", [[1.0, 2.0], [3.0, 4.0]])
    print(json.dumps({"key": module.key, "from_cache": module.from_cache,
                      "build_seconds": module.build_seconds, "affine": values.tolist()}))


if __name__ == "__main__":
    main()
