"""The flaregen error hierarchy.

Every error that bad input can cause is a :class:`FlaregenError`; the CLI turns one into a
single-line message and exit status 2. Errors about user input also derive from
:class:`ValueError` so that callers who do not know flaregen can still catch them.

    FlaregenError
    ├── InputError(ValueError)          bad input in general
    │   ├── LensSpecError               a lens file or lens dictionary is malformed
    │   ├── GlassError                  an unknown glass name or a bad glass spec
    │   ├── GhostError                  a reflection sequence that is not a valid ghost
    │   ├── ImageError                  an unreadable or unsuitable image
    │   ├── OptionError                 a bad option value (CLI or API)
    │   └── ShotError                   a malformed shot file (frame sequence)
    ├── FitError(ValueError)            a refit that cannot be done (too few valid samples)
    ├── CompilerNotFoundError           no C++ compiler
    ├── MissingExtraError               an optional dependency (a pip extra) is not installed
    ├── CompilationError                the compiler failed; carries the command and log path
    ├── CoreError                       the prebuilt renderer core is missing or stale
    └── CacheError                      the build cache cannot be used (unwritable, not a
                                        folder, a lock not obtained in time)

:class:`CacheWarning` (a RuntimeWarning) reports a damaged cache entry that was set aside.
"""

from __future__ import annotations

__all__ = [
    "CacheError",
    "CacheWarning",
    "CompilationError",
    "CompilerNotFoundError",
    "CoreError",
    "FitError",
    "FlaregenError",
    "GhostError",
    "GlassError",
    "ImageError",
    "InputError",
    "LensSpecError",
    "MissingExtraError",
    "OptionError",
    "ShotError",
]


class FlaregenError(Exception):
    """Base of every error flaregen raises on purpose."""


class InputError(FlaregenError, ValueError):
    """Bad input: the message names the file, field or value and what is accepted."""


class LensSpecError(InputError):
    """A lens prescription (TOML, .fx or dictionary) is malformed or physically impossible."""


class GlassError(InputError):
    """An unknown glass name, or a glass spec that is neither a name nor {nd, vd}."""


class GhostError(InputError):
    """A reflection sequence that does not describe a ghost of the given lens."""


class ImageError(InputError):
    """An image that cannot be read or has the wrong shape."""


class OptionError(InputError):
    """An option value outside what is accepted."""


class ShotError(InputError):
    """A shot file (a frame sequence's description) that is malformed: the message names
    the file, the key and what is accepted."""


class FitError(FlaregenError, ValueError):
    """A least-squares refit that cannot be done reliably (e.g. too few valid rays)."""


class FitWarning(UserWarning):
    """A fitted kernel that stays above the requested error target (the render goes on)."""


class CompilerNotFoundError(FlaregenError):
    """No C++ compiler could be found."""


class MissingExtraError(FlaregenError):
    """A feature needs an optional dependency that is not installed; the message names the
    feature and the pip extra that brings it."""


class CompilationError(FlaregenError):
    """The C++ compiler failed.

    Attributes:
        cmd: the command line that failed (list of strings).
        log_path: path of the file that holds the compiler's full output.
    """

    def __init__(self, message: str, cmd: list[str], log_path: str):
        super().__init__(f"{message}\n  command: {' '.join(cmd)}\n  compiler log: {log_path}")
        self.cmd = cmd
        self.log_path = log_path


class CoreError(FlaregenError):
    """The renderer core extension ``flaregen._core`` is not built, or was built from other
    C++ sources than those installed; the message says what to run."""


class CacheError(FlaregenError):
    """The build cache cannot be used; the message names the folder or file, what failed,
    and ``FLAREGEN_CACHE`` (to choose another folder)."""


class CacheWarning(RuntimeWarning):
    """A damaged cache entry was moved to the cache's ``quarantine/`` and will be rebuilt."""
