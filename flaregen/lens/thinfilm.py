"""Angle-dependent reflectance of an interface carrying a lossless thin-film stack.

Takes the indices of the two media, an optional
:class:`~flaregen.lens.coating.FilmStack`, wavelengths (nm) and incidence cosines, all
numpy-broadcast together; returns the s- and p-polarised power reflectances (and, from
:func:`response`, the amplitude coefficients and transmittances). :func:`normal_reflectance`
is the power reflectance at normal incidence of a lens file's coating (a quarter-wave
:class:`~flaregen.lens.coating.Coating` by the Airy formula, or a stack), bare where it is
not between air and glass.

Geometry and direction. A stack's layers are listed from the *outer* medium (the side the
coating faces, normally air) towards the *substrate* (the glass). :func:`reflectance` takes
light arriving from the outer medium, with the cosine measured there;
:func:`reflectance_from_substrate` takes light arriving from the substrate (a ray inside the
glass meeting its coated glass-air surface), with the cosine measured in the glass, and meets
the layers in reverse order. Both are :func:`response`, which is written in the light's order:
incident medium, layers in the order met, exit medium.

Reciprocity. The films are lossless, so the power reflectance of a ray is the same from either
side: ``reflectance_from_substrate(..., cos_s)`` equals ``reflectance(..., cos_o)`` when
``n_outer sin(theta_o) = n_substrate sin(theta_s)``. This holds for R (and T) only: the complex
amplitude r of an asymmetric stack has a different phase from the two sides, and using the
outer-side layer order for light from the substrate gives a wrong R.

Method: the recursive Airy summation of Abelès (Born & Wolf, "Principles of Optics", 7th ed.,
sec. 1.6.4-1.6.5; Macleod, "Thin-Film Optical Filters", 4th ed., ch. 2). With the invariant
N = n_0 sin(theta_0) and, per medium, q_j = n_j cos(theta_j) = sqrt(n_j^2 - N^2), the tilted
admittances are eta_s = q and eta_p = n^2 / q (Macleod's sign convention for p, so that
r_s = r_p at normal incidence). Interface j-1 -> j has r = (eta_{j-1} - eta_j) / (eta_{j-1} +
eta_j) and t = 2 eta_{j-1} / (eta_{j-1} + eta_j) (tangential fields). From the substrate
outwards, each layer of thickness d_j and phase thickness delta_j = 2 pi q_j d_j / lambda
folds the part behind it, seen from inside the layer as (r, t), into

    r <- (r_{j-1,j} + r e^{-2 i delta_j}) / (1 + r_{j-1,j} r e^{-2 i delta_j})
    t <- t_{j-1,j} t e^{-i delta_j} / (1 + r_{j-1,j} r e^{-2 i delta_j})

and R = |r|^2, T = Re(eta_exit) / Re(eta_incident) |t|^2. The arithmetic is complex
throughout; where N > n_j the wave is evanescent and q_j = -i sqrt(N^2 - n_j^2) (the branch
that decays along +z for the time factor e^{i omega t}), so total internal reflection at the
exit medium gives |r| = 1 and T = 0 (set exactly). Film indices are non-dispersive.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import InputError
from .coating import Coating, FilmStack

__all__ = ["FilmStack", "Response", "normal_reflectance", "reflectance",
           "reflectance_from_substrate", "response", "unpolarised"]


class Response(NamedTuple):
    """Amplitude coefficients (complex; Macleod's convention) and power fractions, s and p."""

    rs: np.ndarray
    rp: np.ndarray
    Rs: np.ndarray
    Rp: np.ndarray
    Ts: np.ndarray
    Tp: np.ndarray


def _checked(name: str, value, low: float, high: float | None = None,
             strict: bool = False) -> np.ndarray:
    if np.iscomplexobj(value):
        raise InputError(f"{name} must be real (lossless media and films), got {value!r}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number or an array of numbers, got {value!r}") \
            from None
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {value!r}")
    bad = (arr <= low) if strict else (arr < low)
    if high is not None:
        bad = bad | (arr > high)
    if np.any(bad):
        span = f"{'>' if strict else '>='} {low}" + ("" if high is None else f" and <= {high}")
        raise InputError(f"{name} must be {span}, got {arr[bad].ravel()[0]!r}")
    return arr


def _normal_component(n, invariant_sq) -> np.ndarray:
    """q = n cos(theta) = sqrt(n^2 - N^2) on the decaying branch (Re q >= 0, Im q <= 0)."""
    q = np.sqrt(np.asarray(n * n - invariant_sq, dtype=complex))
    return np.where(q.imag > 0.0, -q, q)


def _interface(qa, qb, na_sq, nb_sq):
    """(r_s, t_s, r_p, t_p) of the interface a -> b; equal media give r = 0, t = 1."""
    with np.errstate(invalid="ignore", divide="ignore"):
        den_s = qa + qb
        den_p = na_sq * qb + nb_sq * qa
        same = (den_s == 0) | (den_p == 0)  # both q vanish: n_a = n_b at grazing incidence
        rs = np.where(same, 0.0, (qa - qb) / den_s)
        ts = np.where(same, 1.0, 2.0 * qa / den_s)
        rp = np.where(same, 0.0, (na_sq * qb - nb_sq * qa) / den_p)
        tp = np.where(same, 1.0, 2.0 * na_sq * qb / den_p)
    return rs, ts, rp, tp


def response(n_incident, n_exit, stack: FilmStack | None, wavelength_nm,
             cos_theta_incident) -> Response:
    """Full response of the stack for light going from ``n_incident`` into ``n_exit``.

    The layers are met in ``stack.layers`` order. ``cos_theta_incident`` in [0, 1] is the
    cosine of the angle of incidence in the incident medium; indices are real and >= 1;
    ``wavelength_nm`` > 0 (vacuum). Every argument broadcasts. R + T = 1 for these lossless
    films; beyond the critical angle of the exit medium Rs = Rp = 1 and Ts = Tp = 0.
    """
    return _solve(*_arguments(("n_incident", "n_exit", "cos_theta_incident"), n_incident,
                              n_exit, stack, wavelength_nm, cos_theta_incident))


def _arguments(names, n_a, n_b, stack, wavelength_nm, cos_theta):
    if stack is not None and not isinstance(stack, FilmStack):
        raise InputError(f"stack must be a FilmStack or None, got {stack!r}")
    n_a = _checked(names[0], n_a, 1.0)
    n_b = _checked(names[1], n_b, 1.0)
    lam = _checked("wavelength_nm", wavelength_nm, 0.0, strict=True)
    c0 = _checked(names[2], cos_theta, 0.0, 1.0)
    return n_a, n_b, stack, lam, c0


def _solve(n0, ne, stack, lam, c0) -> Response:
    """:func:`response` on validated arrays: incident n0, exit ne, layers in light order."""
    layers = () if stack is None else stack.layers
    n0, ne, lam, c0 = np.broadcast_arrays(n0, ne, lam, c0)

    invariant_sq = (n0 * n0) * (1.0 - c0 * c0)  # (n sin theta)^2, the same in every medium
    indices = [n0, *(np.full(n0.shape, n) for n, _ in layers), ne]
    qs = [(n0 * c0).astype(complex)]
    qs += [_normal_component(n, invariant_sq) for n in indices[1:]]
    sq = [n * n for n in indices]

    rs, ts, rp, tp = _interface(qs[-2], qs[-1], sq[-2], sq[-1])
    for j in range(len(layers), 0, -1):
        phase = np.exp(-2j * np.pi * qs[j] * layers[j - 1][1] / lam)  # e^{-i delta_j}
        phase2 = phase * phase
        ars, ats, arp, atp = _interface(qs[j - 1], qs[j], sq[j - 1], sq[j])
        den_s = 1.0 + ars * rs * phase2
        den_p = 1.0 + arp * rp * phase2
        ts = ats * ts * phase / den_s
        tp = atp * tp * phase / den_p
        rs = (ars + rs * phase2) / den_s
        rp = (arp + rp * phase2) / den_p

    Rs = np.abs(rs) ** 2
    Rp = np.abs(rp) ** 2
    qe = qs[-1]
    tir = invariant_sq > sq[-1]  # evanescent in the exit medium: |r| = 1 up to rounding
    Rs = np.where(tir, 1.0, Rs)
    Rp = np.where(tir, 1.0, Rp)
    graze = c0 <= 0.0  # no power arrives; T is its limit 1 - R
    dark = (qe.real <= 0.0) & ~graze  # beyond or at the critical angle: no power crosses
    with np.errstate(invalid="ignore", divide="ignore"):
        Ts = qe.real / (n0 * c0) * np.abs(ts) ** 2
        # eta_p = n^2 / q: Re(eta_exit) / eta_incident = n_e^2 Re(1 / q_e) / (n_0 / c_0)
        Tp = sq[-1] * (1.0 / qe).real / (n0 / c0) * np.abs(tp) ** 2
    Ts = np.where(dark, 0.0, np.where(graze, 1.0 - Rs, Ts))
    Tp = np.where(dark, 0.0, np.where(graze, 1.0 - Rp, Tp))
    return Response(rs, rp, Rs, Rp, Ts, Tp)


def reflectance(n_outer, n_substrate, stack: FilmStack | None, wavelength_nm,
                cos_theta_outer):
    """(Rs, Rp) for light arriving from the outer medium at cosine ``cos_theta_outer``.

    ``stack`` (None: bare interface) lies between the outer medium (index ``n_outer``) and the
    substrate (``n_substrate``), its layers listed from the outer side. Wavelength in nm;
    arguments broadcast; the results are float arrays of the broadcast shape.
    """
    res = _solve(*_arguments(("n_outer", "n_substrate", "cos_theta_outer"), n_outer,
                             n_substrate, stack, wavelength_nm, cos_theta_outer))
    return res.Rs, res.Rp


def reflectance_from_substrate(n_outer, n_substrate, stack: FilmStack | None, wavelength_nm,
                               cos_theta_substrate):
    """(Rs, Rp) for light arriving from the substrate at cosine ``cos_theta_substrate``.

    Same stack and media as :func:`reflectance` (layers listed from the outer side); the light
    meets them in reverse order. Beyond the critical angle (e.g. glass to air) R = 1. For a
    real outer angle this equals :func:`reflectance` at the Snell-conjugate angle.
    """
    n_o, n_s, stack, lam, c_s = _arguments(("n_outer", "n_substrate", "cos_theta_substrate"),
                                           n_outer, n_substrate, stack, wavelength_nm,
                                           cos_theta_substrate)
    res = _solve(n_s, n_o, None if stack is None else stack.reversed(), lam, c_s)
    return res.Rs, res.Rp


def unpolarised(Rs, Rp) -> np.ndarray:
    """Reflectance (or transmittance) of unpolarised light: 0.5 (Rs + Rp)."""
    return 0.5 * (np.asarray(Rs) + np.asarray(Rp))


def normal_reflectance(n1, n2, coating, wavelength_nm):
    """Power reflectance at normal incidence between indices ``n1`` and ``n2``.

    A coating applies only between air (n = 1) and glass; cemented (glass-glass) interfaces are
    bare whatever the spec says.
    """
    n1 = np.asarray(n1, dtype=float)
    n2 = np.asarray(n2, dtype=float)
    bare = ((n1 - n2) / (n1 + n2)) ** 2
    if coating is None:
        return bare
    outer = np.minimum(n1, n2)
    glass = np.maximum(n1, n2)
    if not isinstance(coating, Coating):  # a film stack: thin-film optics at cos = 1
        rs, _ = reflectance(outer, glass, coating, wavelength_nm, 1.0)
        return np.where(np.isclose(outer, 1.0), rs, bare)
    nc = coating.index
    r01 = (outer - nc) / (outer + nc)
    r12 = (nc - glass) / (nc + glass)
    delta = 2.0 * np.pi * nc * (coating.design_wavelength_nm / (4.0 * nc)) / np.asarray(
        wavelength_nm, dtype=float)
    phase = np.exp(-2j * delta)
    r = (r01 + r12 * phase) / (1.0 + r01 * r12 * phase)
    coated = np.abs(r) ** 2
    is_air_glass = np.isclose(outer, 1.0)
    return np.where(is_air_glass, coated, bare)
