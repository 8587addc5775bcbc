"""``flaregen cache info`` (what the build cache holds) and ``flaregen cache clean``."""

from __future__ import annotations

from datetime import UTC, datetime

from ..build.cache import Cache
from ..settings import add_options

__all__ = ["register"]

_KINDS = ("modules", "objects", "recipes", "logs", "sources", "quarantine", "refits", "forms",
          "tmp")


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB"):
        if n < 1024 or unit == "MiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} GiB"  # pragma: no cover


def _when(t: float | None) -> str:
    if t is None:
        return "-"
    return datetime.fromtimestamp(t, UTC).strftime("%Y-%m-%d %H:%M UTC")


def _existing(folder) -> Cache | None:
    """The cache at ``folder`` (CacheError if it is not a folder), or None if it is absent."""
    cache = Cache(folder, create=False)
    return Cache(folder) if cache.root.exists() else None


def _info(args) -> int:
    cache = _existing(args.cache)
    if cache is None:
        print(f"folder: {Cache(args.cache, create=False).root} (does not exist yet)")
        return 0
    usage = cache.usage()
    print(f"folder: {usage.root}")
    print(f"size: {_size(usage.bytes)}")
    print(", ".join(f"{kind}: {usage.counts[kind]}" for kind in _KINDS))
    print(f"oldest: {_when(usage.oldest)}, newest: {_when(usage.newest)}")
    return 0


def _clean(args) -> int:
    cache = _existing(args.cache)
    if cache is None:
        print(f"nothing to clean: {Cache(args.cache, create=False).root} does not exist")
        return 0
    older = None if args.older_than is None else args.older_than * 86400
    done = cache.clean(older)
    removed = ", ".join(f"{done[kind]} {kind}" for kind in ("modules", "objects", "recipes",
                                                            "refits", "forms", "logs",
                                                            "quarantine"))
    busy = f"; kept {done['busy']} in use by a running build" if done["busy"] else ""
    print(f"removed {removed} from {cache.root}; freed {_size(done['bytes'])}{busy}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("cache", help="inspect or clean the build cache")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    for name, run, text in (("info", _info, "folder, size, entry counts and ages"),
                            ("clean", _clean, "remove cached modules, objects, recipes and "
                                              "logs (entries being built are kept)")):
        q = actions.add_parser(name, help=text)
        add_options(q, ("cache",))
        q.set_defaults(run=run)
        if name == "clean":
            add_options(q, ("older_than",), defaults=True)
