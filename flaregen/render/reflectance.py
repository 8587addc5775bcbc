"""Angle-dependent reflectance tables of the render: coatings at each ray's angle of incidence.

Takes the lens, the render's paths and wavelengths; returns the tables the native renderer
interpolates (``cpp_runtime/fg_fresnel.hpp``): one row per (reflecting surface, side,
wavelength) met by any path, holding Rs and Rp at ``SAMPLES`` incidence cosines
0, 1/(SAMPLES-1), .., 1, plus per path its reflections' rows and the transmission of the rest
of the path (its refractions, at normal incidence).

Physics: :mod:`flaregen.lens.thinfilm` (Abelès' recursion, s and p). An air-glass surface
carries its coating's film stack (the layers face the air; light from inside the glass meets
them in reverse); a glass-glass (cemented) interface is bare, as at normal incidence
(:func:`flaregen.lens.thinfilm.normal_reflectance`), so at cos = 1 the table equals today's
normal-incidence factor. Linear interpolation in the cosine over 4097 samples is within
4e-6 of the exact reflectance where R < 0.1 and within 1 % on the steep rise to total
internal reflection (light from the glass near its critical angle; tests/test_fresnel_angle.py).
Blocks are kept on disk and in memory (:mod:`.array_cache`): a warm render computes none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..ghosts import path_transmission
from ..lens.model import Lens
from ..lens.thinfilm import FilmStack, reflectance, reflectance_from_substrate
from ..path import Event, path_events
from .array_cache import cached_array

__all__ = ["SAMPLES", "ReflectanceTables", "event_reflectance", "reflectance_tables"]

SAMPLES = 4097


def _indices(ev: Event, wavelengths_nm) -> tuple[np.ndarray, np.ndarray]:
    return (np.asarray(ev.medium_in.index(wavelengths_nm), dtype=float),
            np.asarray(ev.medium_out.index(wavelengths_nm), dtype=float))


def event_reflectance(lens: Lens, ev: Event, wavelength_nm, cos_theta):
    """(Rs, Rp) of event ``ev`` (light arriving in ``ev.medium_in`` at incidence cosine
    ``cos_theta``, measured there); arguments broadcast."""
    n_in, n_out = _indices(ev, wavelength_nm)
    coating = lens.surfaces[ev.surface].coating
    outer = np.minimum(n_in, n_out)
    air_glass = bool(np.all(np.isclose(outer, 1.0)))
    stack = FilmStack.from_coating(coating) if air_glass else None
    if stack is None or bool(np.all(n_in <= n_out)):
        return reflectance(n_in, n_out, stack, wavelength_nm, cos_theta)
    return reflectance_from_substrate(n_out, n_in, stack, wavelength_nm, cos_theta)


def _block(lens: Lens, ev: Event, wl: np.ndarray, cosines: np.ndarray) -> np.ndarray:
    """(L, 2, S) Rs and Rp of event ``ev``, from the disk cache when it has them."""
    n_in, n_out = _indices(ev, wl)
    coating = lens.surfaces[ev.surface].coating
    parts = (FilmStack.from_coating(coating), n_in, n_out, wl, cosines)

    def compute():
        rs, rp = event_reflectance(lens, ev, wl[:, None], cosines[None, :])
        return np.stack([rs, rp], axis=1)

    return cached_array("reflectance", parts, compute,
                        ("lens/thinfilm.py", "render/reflectance.py"))


@dataclass(frozen=True)
class ReflectanceTables:
    """The renderer's tables: ``table`` (rows, 2, SAMPLES) Rs and Rp against the cosine;
    ``rows[path_id][li]`` the rows of that path's reflections (in path order) at
    wavelength index li; ``events[path_id]`` the reflections' event indices;
    ``transmission[path_id]`` the refractions' transmission per wavelength."""

    table: np.ndarray
    rows: list[list[list[int]]]
    events: list[tuple[int, ...]]
    transmission: list[np.ndarray]


def reflectance_tables(lens: Lens, paths: list, wavelengths_nm) -> ReflectanceTables:
    """The tables for ``paths`` (None: the primary path, which has no reflections)."""
    wl = np.atleast_1d(np.asarray(wavelengths_nm, dtype=float))
    cosines = np.linspace(0.0, 1.0, SAMPLES)
    keys: dict[tuple, int] = {}
    blocks: list[np.ndarray] = []
    rows, events, transmission = [], [], []
    factors: dict = {}  # the refractions' factors, shared by the paths
    for path in paths:
        evs = path_events(lens, path)
        reflect = tuple(k for k, ev in enumerate(evs) if ev.reflect)
        per_wl = [[] for _ in wl]
        for k in reflect:
            ev = evs[k]
            key = (ev.surface, ev.direction)
            if key not in keys:
                keys[key] = len(blocks)
                blocks.append(_block(lens, ev, wl, cosines))  # (L, 2, S)
            for li in range(len(wl)):
                per_wl[li].append(keys[key] * len(wl) + li)
        rows.append(per_wl)
        events.append(reflect)
        transmission.append(np.atleast_1d(path_transmission(lens, path, wl,
                                                            reflections=False,
                                                            factors=factors)))
    if blocks:
        table = np.ascontiguousarray(np.clip(np.concatenate(blocks, axis=0), 0.0, 1.0))
    else:
        table = np.zeros((0, 2, SAMPLES))
    return ReflectanceTables(table, rows, events, transmission)
