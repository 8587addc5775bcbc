"""The ground floor of flaregen's caches: verified content-addressed blobs, locks, staging,
quarantine and cleaning in one folder (see :mod:`flaregen.store.core` for the layout).

It imports nothing from flaregen but :mod:`flaregen.errors`; the build cache
(:mod:`flaregen.build.cache`), the refit cache (:mod:`flaregen.passes.refit_jobs`) and the
render's array cache (:mod:`flaregen.render.array_cache`) stand on it.
"""

from .core import Entry, Store, Usage, default_cache_dir, last_use, touch
from .digest import file_sha256, remember, sha256_of
from .locks import env_seconds, lock_timeout

__all__ = ["Entry", "Store", "Usage", "default_cache_dir", "env_seconds", "file_sha256",
           "last_use", "lock_timeout", "remember", "sha256_of", "touch"]
