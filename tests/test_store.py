"""The store under the caches: verified blobs (damage is quarantined, reported and computed
again; a stale layout is never read), writers in two processes leave one good blob, cleaning
removes the least recently used entries first, and the store and the passes keep to their
floors (the store imports only flaregen.errors, the passes never flaregen.build)."""

from __future__ import annotations

import ast
import hashlib
import os
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import pytest

from flaregen.build.cache import Cache
from flaregen.errors import CacheError, CacheWarning, OptionError
from flaregen.store import Store

PACKAGE = Path(__file__).resolve().parents[1] / "flaregen"


def _age(paths, seconds_ago: float) -> None:
    t = time.time() - seconds_ago
    for path in paths:
        os.utime(path, (t, t))


def test_a_damaged_blob_is_quarantined_reported_and_computed_again(tmp_path):
    store = Store(tmp_path)
    data = b'{"coefficients": [1.5, 2.5]}'
    assert store.get("refits", "abc123") is None  # absent: nothing to report
    assert store.put("refits", "abc123", data)
    path = tmp_path / "refits" / "abc123.json"
    assert path.read_bytes() == data
    assert (tmp_path / "refits" / "abc123.sha256").read_text() == hashlib.sha256(data).hexdigest()
    assert store.get("refits", "abc123") == data

    path.write_bytes(data.replace(b"1.5", b"9.5"))  # same size, other bytes
    with pytest.warns(CacheWarning, match=r"damaged cache entry .*abc123\.json .*sha256"):
        assert store.get("refits", "abc123") is None
    (grave,) = (tmp_path / "quarantine").iterdir()
    assert sorted(p.name for p in grave.iterdir()) == ["abc123.json", "abc123.sha256"]
    assert not path.exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert store.get("refits", "abc123") is None  # gone: the caller computes it again
        assert store.put("refits", "abc123", data)
        assert store.get("refits", "abc123") == data


def test_a_blob_of_an_older_layout_is_never_read(tmp_path):
    folder = tmp_path / "arrays" / "reflectance"
    folder.mkdir(parents=True)
    (folder / "feed42.npy").write_bytes(b"written by an older flaregen, without a sha256")
    store = Store(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert store.get("arrays/reflectance", "feed42") is None


@pytest.mark.parametrize(("kind", "key"), [("objects", "abc"), ("refits", "../x"),
                                           ("arrays/../modules", "abc"), ("refits", "")])
def test_unknown_kinds_and_keys_are_refused(tmp_path, kind, key):
    with pytest.raises(CacheError, match="no cache entry kind"):
        Store(tmp_path).put(kind, key, b"x")


_WRITER = textwrap.dedent("""
    import sys
    from flaregen.store import Store
    store = Store(sys.argv[1])
    payload = bytes([int(sys.argv[2])]) * (1 << 18)
    for _ in range(int(sys.argv[3])):
        assert store.put("refits", "shared", payload)
""")


def test_two_writing_processes_leave_one_good_blob(tmp_path):
    """Two processes write different bytes under one key 100 times each while this one
    reads: every read gives one writer's bytes whole (or nothing before the first write),
    none is judged damaged, and the blob left is one of the two."""
    payloads = {bytes([n]) * (1 << 18) for n in (7, 9)}
    store = Store(tmp_path)
    writers = [subprocess.Popen([sys.executable, "-c", _WRITER, str(tmp_path), str(n), "100"])
               for n in (7, 9)]
    seen = set()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a torn pair judged damaged would warn
            while any(w.poll() is None for w in writers):
                seen.add(store.get("refits", "shared"))
            assert [w.wait() for w in writers] == [0, 0]
            left = store.get("refits", "shared")
    finally:
        for w in writers:
            w.kill()
            w.wait()
    assert left in payloads and seen - {None} <= payloads
    assert not (tmp_path / "quarantine").exists() or not any((tmp_path / "quarantine").iterdir())
    assert sorted(p.name for p in (tmp_path / "refits").iterdir()) == ["shared.json",
                                                                     "shared.sha256"]


def test_clean_removes_the_least_recently_used_blobs_first(tmp_path):
    store = Store(tmp_path)
    data = {key: bytes([i]) * 1000 for i, key in enumerate(("a", "b", "c"))}
    for key, blob in data.items():
        store.put("refits", key, blob)
    for age, key in ((300, "a"), (200, "b"), (100, "c")):
        _age((tmp_path / "refits").glob(f"{key}.*"), age)
    assert store.get("refits", "a") == data["a"]  # a read is a use: now b is the oldest

    entry = 1000 + 64  # the bytes and their sha256 in hex
    done = store.clean(max_bytes=2 * entry)
    assert done["refits"] == 1 and done["bytes"] >= entry  # (and the free lock files)
    assert sorted(p.stem for p in (tmp_path / "refits").glob("*.json")) == ["a", "c"]
    assert store.get("refits", "c") == data["c"]

    _age((tmp_path / "refits").glob("c.*"), 1000)
    done = store.clean(older_than=500)  # c was last used 1000 s ago, a just now
    assert done["refits"] == 1 and store.get("refits", "c") is None
    assert store.get("refits", "a") == data["a"]
    assert store.clean()["refits"] == 1 and not list((tmp_path / "refits").iterdir())
    with pytest.raises(OptionError, match="max_bytes=-1: expected a number >= 0"):
        store.clean(max_bytes=-1)


def test_the_build_cache_cleans_modules_objects_and_blobs_by_last_use(tmp_path):
    """Entries of every kind in one order of last use: a module found by a lookup and an
    object found sound count as used now, whatever their files' times."""
    cache = Cache(tmp_path)
    objects = {}
    for key in ("k1", "k2"):
        obj = cache.object_path(key)
        obj.write_bytes(key.encode() * 500)
        digest = hashlib.sha256(obj.read_bytes()).hexdigest()
        obj.with_suffix(".json").write_text(
            f'{{"format": 2, "sha256": "{digest}", "size": 1000, "compile_seconds": 1.0}}')
        objects[key] = [obj, obj.with_suffix(".json")]
    cache.put("refits", "r1", b"x" * 1000)
    module = cache.module_dir("m1")
    module.mkdir()
    (module / "lib.so").write_bytes(b"\0" * 1000)
    _age(objects["k1"], 400)
    _age(objects["k2"], 100)
    _age((tmp_path / "refits").iterdir(), 300)
    _age([module, module / "lib.so"], 200)
    assert cache.object_ok("k1")  # used now: k2 becomes the least recently used object

    order = []
    for _ in range(3):
        held = sum(p.stat().st_size for sub in ("objects", "refits", "modules")
                   for p in (tmp_path / sub).rglob("*") if p.is_file())
        done = cache.clean(max_bytes=held - 1)  # one entry too many
        order += [kind for kind in ("objects", "refits", "modules") if done[kind]]
    assert order == ["refits", "modules", "objects"]
    assert cache.object_ok("k1") and not cache.object_path("k2").exists()


def _imports(path: Path) -> set[str]:
    """The flaregen modules that ``path`` imports, anywhere in it (function-local too)."""
    package = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
            found.add(f"{base}.{node.module}" if node.module else base)
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("flaregen"):
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("flaregen"))
    return found


def test_the_store_is_a_ground_floor_and_the_passes_stand_on_it():
    for path in sorted((PACKAGE / "store").glob("*.py")):
        outside = {m for m in _imports(path) if not m.startswith("flaregen.store")}
        assert outside <= {"flaregen.errors"}, (path.name, outside)
    for path in sorted((PACKAGE / "passes").glob("*.py")):
        assert not {m for m in _imports(path) if m.startswith("flaregen.build")}, path.name
    assert "flaregen.store" in _imports(PACKAGE / "passes" / "refit_jobs.py")
