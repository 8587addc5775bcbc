"""Light paths through a lens as sequences of surface events.

Takes a :class:`~flaregen.lens.Lens` and a reflection sequence: ``None`` for the primary path;
``(a, b)`` for a 2-bounce ghost (reflect at surface a, so the ray travels backwards, then at
surface b < a, so it travels forwards again); ``(a, b, c, d)`` for four bounces. Returns the
tuple of :class:`Event` s the ray meets. The exact tracer and the
polynomial transfer both run this one sequence, so they cannot disagree about the path.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from .errors import GhostError
from .lens.glass import Medium
from .lens.model import Lens

__all__ = ["Event", "path_events", "path_label", "path_name", "reflection_events",
           "reflections_of", "validate_reflections"]


@dataclass(frozen=True)
class Event:
    """The ray meets ``surface`` travelling ``direction`` (+1: +z, -1: -z) in ``medium_in``;
    it refracts into ``medium_out`` or, if ``reflect``, turns back (staying in ``medium_in``)."""

    surface: int
    direction: int
    reflect: bool
    medium_in: Medium
    medium_out: Medium

    @property
    def crosses(self) -> bool:
        """Whether the ray passes through the surface (refraction or a plain crossing)."""
        return not self.reflect


def reflections_of(ghost) -> tuple[int, ...] | None:
    """None for the primary path, else the reflection tuple of a Ghost or a sequence."""
    if ghost is None:
        return None
    return tuple(int(r) for r in getattr(ghost, "reflections", ghost))


def path_label(ghost) -> str:
    """``primary`` or ``(2, 0)``: how reports name a path."""
    refl = reflections_of(ghost)
    return "primary" if refl is None else "(" + ", ".join(map(str, refl)) + ")"


def path_name(ghost) -> str:
    """``p`` or ``g2_0``: a path's name in kernel and file names."""
    refl = reflections_of(ghost)
    return "p" if refl is None else "g" + "_".join(map(str, refl))


def validate_reflections(lens: Lens, reflections: Sequence[int]) -> tuple[int, ...]:
    """Check that a reflection sequence is a ghost of ``lens``; return it as a tuple.

    Rules: an even number of entries; each at a surface that separates two media; the
    backward and forward reflections alternate, so refl[0] > refl[1] < refl[2] > refl[3] ...
    """
    refl = tuple(int(r) for r in reflections)
    n = len(lens.surfaces)
    if not refl or len(refl) % 2:
        raise GhostError(f"a ghost needs an even, non-zero number of reflections, got {refl}")
    for r in refl:
        if not 0 <= r < n:
            raise GhostError(f"ghost {refl}: surface {r} does not exist (0..{n - 1})")
        if not lens.reflects(r):
            raise GhostError(f"ghost {refl}: surface {r} separates identical media and "
                             "reflects nothing; reflecting surfaces: "
                             f"{list(lens.reflecting_surfaces)}")
    for k in range(len(refl) - 1):
        if (k % 2 == 0 and not refl[k] > refl[k + 1]) or (k % 2 == 1 and not refl[k + 1] >
                                                         refl[k]):
            raise GhostError(f"ghost {refl}: reflections must alternate "
                             "a > b < c > d (backward, then forward)")
    return refl


def path_events(lens: Lens, reflections: Sequence[int] | None = None) -> tuple[Event, ...]:
    """The events of the primary path (``None``) or of a ghost, in order."""
    refl = reflections_of(reflections)
    refl = () if refl is None else validate_reflections(lens, refl)
    n = len(lens.surfaces)
    events: list[Event] = []
    position, direction = 0, +1  # next surface to meet, direction of travel
    targets = [*refl, None]
    for target in targets:
        while True:
            i = position
            before, after = lens.medium_before(i), lens.surfaces[i].medium
            inside, outside = (before, after) if direction > 0 else (after, before)
            if i == target:
                events.append(Event(i, direction, True, inside, outside))
                direction = -direction
                position = i + direction
                break
            events.append(Event(i, direction, False, inside, outside))
            position = i + direction
            if target is None and position == n:
                return tuple(events)
    raise AssertionError("unreachable")  # pragma: no cover


def reflection_events(lens: Lens, reflections: Sequence[int] | None) -> tuple[int, ...]:
    """Indices (in path order) of the events where the path reflects (none for the primary
    path)."""
    return tuple(k for k, ev in enumerate(path_events(lens, reflections)) if ev.reflect)
