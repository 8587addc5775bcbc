"""Shipping a built kernel module from the client to Dask workers, content-addressed.

The client builds a shot's kernel sets once (:func:`shipment`: the module's bytes, its cache
key and its sha256, checked against the cache's manifest). A :class:`ModulePlugin` carries
them to every worker, including workers that join or are restarted later; on each it
publishes them into a cache folder of that worker's own (its Dask local directory) after
checking the bytes against the sha256. A frame then loads its module from there
(:func:`load_shipped`, which checks the published file against its sha256 again): a worker
needs no compiler and builds nothing.
"""

from __future__ import annotations

import hashlib
import json
import socket
from dataclasses import dataclass
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

from ..build import Module, load_published
from ..build.cache import MANIFEST, Cache
from ..errors import CacheError

__all__ = ["ModulePlugin", "ModuleRef", "load_shipped", "shipment", "worker_cache_dir"]

_MANIFEST_OWN = ("format", "key", "module", "size", "sha256")


@dataclass(frozen=True)
class ModuleRef:
    """What a frame needs to find its module on a worker: the module's cache ``key``, the
    ``kernel_key`` (optical content) it was built for, its file name and sha256."""

    key: str
    kernel_key: str
    so_name: str
    sha256: str


def shipment(module: Module, kernel_key: str) -> tuple[ModuleRef, bytes, dict]:
    """The reference, bytes and manifest of a built module, checked against its manifest."""
    manifest = json.loads((Path(module.path).parent / MANIFEST).read_text())
    data = Path(module.path).read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    if digest != manifest.get("sha256"):
        raise CacheError(f"{module.path} differs from the sha256 of its manifest; "
                         "run `flaregen cache clean` and render again")
    extra = {k: v for k, v in manifest.items() if k not in _MANIFEST_OWN}
    return ModuleRef(module.key, kernel_key, Path(module.path).name, digest), data, extra


def worker_cache_dir(local_directory: str | Path) -> Path:
    """The cache folder a worker keeps shipped modules in."""
    return Path(local_directory) / "flaregen-shipped"


def install(root: Path, ref: ModuleRef, data: bytes, manifest: dict) -> Path:
    """Publish shipped bytes into the cache at ``root`` (sha256 checked first)."""
    if hashlib.sha256(data).hexdigest() != ref.sha256:
        raise CacheError(f"shipped module {ref.key[:16]} does not match its sha256 "
                         f"{ref.sha256[:16]}; not installed")
    cache = Cache(root)
    found = cache.published(ref.key)
    if found is not None:
        return found
    with cache.lock(ref.key):
        found = cache.published(ref.key, heal=True)
        if found is not None:
            return found
        with cache.staging("shipped") as stage:
            (stage / ref.so_name).write_bytes(data)
            record = {**manifest, "shipped_from": manifest.get("shipped_from",
                                                               socket.gethostname())}
            return cache.publish(stage, ref.key, ref.so_name, record)


def load_shipped(ref: ModuleRef, local_directory: str | Path) -> Module:
    """The shipped module ``ref`` on this worker, its file checked against the sha256."""
    root = worker_cache_dir(local_directory)
    cache = Cache(root)
    manifest = cache.manifest(ref.key)
    if manifest is None or manifest.get("sha256") != ref.sha256:
        raise CacheError(f"module {ref.key[:16]} was not shipped to this worker ({root}), "
                         "or differs from its sha256")
    return load_published(ref.key, cache_dir=root)


class ModulePlugin(WorkerPlugin):
    """Installs the shipped modules on every worker it reaches (see the module docstring)."""

    def __init__(self, modules: list[tuple[ModuleRef, bytes, dict]]):
        self.modules = modules
        self.name = "flaregen-modules-" + hashlib.sha256(
            "".join(sorted(ref.key for ref, _, _ in modules)).encode()).hexdigest()[:16]

    def setup(self, worker) -> None:
        root = worker_cache_dir(worker.local_directory)
        for ref, data, manifest in self.modules:
            install(root, ref, data, manifest)
