"""Named passes of one shape, PolySystem -> PolySystem, and their text specs.

Every pass is registered under a name with the options it takes, so the CLI, the benchmark and
tests apply them alike: ``apply_passes(system, ["budget:0.25px", "refit"], lens=...)``.

Spec grammar: ``name`` or ``name:value``; a value ending in ``px`` or ``um`` is a budget in
sensor pixels or micrometres; ``bake:lambda=550`` fixes an input.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from ..errors import OptionError
from ..poly.system import PolySystem

__all__ = ["PASSES", "PassSpec", "apply_passes", "parse_pass", "register_pass"]


@dataclass(frozen=True)
class PassSpec:
    """A parsed pass spec: the pass name and its keyword options."""

    name: str
    options: tuple[tuple[str, object], ...] = ()
    text: str = field(default="", compare=False)

    def __str__(self) -> str:
        if self.text:
            return self.text
        if not self.options:
            return self.name
        return self.name + ":" + ",".join(f"{k}={v}" for k, v in self.options)


@dataclass(frozen=True)
class _Entry:
    fn: Callable[..., PolySystem]
    help: str
    value_parser: Callable[[str], dict]


PASSES: dict[str, _Entry] = {}


def register_pass(name: str, help: str, value_parser: Callable[[str], dict] | None = None):
    """Decorator: register ``fn(system, *, lens=None, **options) -> PolySystem``."""
    def wrap(fn):
        PASSES[name] = _Entry(fn, help, value_parser or _no_value(name))
        return fn
    return wrap


def _no_value(name: str):
    def parse(value: str) -> dict:
        if value:
            raise OptionError(f"pass {name!r} takes no value, got {value!r}")
        return {}
    return parse


def parse_pass(text: str) -> PassSpec:
    """Parse ``name[:value]`` into a :class:`PassSpec` (options checked by the pass)."""
    name, _, value = text.strip().partition(":")
    name = name.strip().lower()
    if name not in PASSES:
        raise OptionError(f"unknown pass {name!r}; accepted: "
                          + "; ".join(f"{n} ({e.help})" for n, e in sorted(PASSES.items())))
    options = PASSES[name].value_parser(value.strip())
    return PassSpec(name, tuple(sorted(options.items())), text.strip())


def apply_passes(system: PolySystem, specs: Sequence[str | PassSpec], lens=None) -> PolySystem:
    """Apply passes in order (each a ``name[:value]`` string or a :class:`PassSpec`)."""
    for spec in specs:
        parsed = parse_pass(spec) if isinstance(spec, str) else spec
        system = PASSES[parsed.name].fn(system, lens=lens, **dict(parsed.options))
    return system
