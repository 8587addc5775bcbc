"""Refit: least-squares coefficients of a system's kept terms against the exact tracer.

Takes a PolySystem and its lens (path and wavelength default to the system's own); returns the
same terms with new coefficients that minimise the squared error to exact-tracer samples of
the same path over the domain: rays that pass every aperture and the stop and land on the
sensor, drawn until there are ``samples`` of them. The inputs are normalised to the domain
(x, y by the domain radius, dx, dy by sin(field); lambda keeps its 550 / 110 nm scaling), so
the monomial columns are of order one and the problem is well conditioned; the result keeps
that normalisation (``input_offset`` / ``input_scale``) and the kernels apply it.

Why not Levenberg-Marquardt (the seed's attempt): the polynomial is linear in its
coefficients, so the least-squares problem is linear and one solve (SVD-based ``lstsq``) gives
the exact minimiser; an iterative non-linear method can only reach the same point. The seed's
refit changed nothing because its ground truth was its own truncated element maps, i.e. the
polynomial fitted itself; here the ground truth is the exact tracer.
"""

from __future__ import annotations

import numpy as np

from ..domain import landing_samples
from ..errors import FitError, OptionError
from ..outputs import Role
from ..poly.system import PolySystem, monomial_values, power_table
from .registry import register_pass

__all__ = ["MIN_SAMPLES_PER_TERM", "SPECTRAL_DEGREE", "refit", "refit_wavelengths"]

MIN_SAMPLES_PER_TERM = 10
SPECTRAL_DEGREE = 6  # Chebyshev degree in wavelength of a joint refit's coefficients


def exact_targets(system: PolySystem, data) -> list[np.ndarray]:
    """The exact values of each output (by its role) on the landing rays."""
    columns = {Role.X: 0, Role.Y: 1, Role.DX: 2, Role.DY: 3}
    out = []
    for name, spec in zip(system.outputs, system.roles, strict=True):
        role = None if spec is None else spec.role
        if role in columns:
            out.append(data.exact[:, columns[role]])
        elif role in (Role.STOP_X, Role.STOP_Y) and spec.index < data.stop_points.shape[1]:
            out.append(data.stop_points[:, spec.index, 0 if role is Role.STOP_X else 1])
        elif role is Role.RIM_R2 and spec.index < data.hits.shape[1]:
            hit = data.hits[:, spec.index]
            out.append(hit[:, 0] ** 2 + hit[:, 1] ** 2)
        elif role is Role.COS_I and spec.index < data.cosines.shape[1]:
            out.append(data.cosines[:, spec.index])
        else:
            raise FitError(f"cannot refit output {name!r}: the exact tracer gives x, y, dx, "
                           f"dy, {data.stop_points.shape[1]} stop crossing(s) and "
                           f"{data.hits.shape[1]} event hit points and cosines (rim0.., "
                           "cos0..) for this path")
    return out


def _normalisation(system: PolySystem, lens) -> tuple[tuple[float, ...], tuple[float, ...]]:
    offsets, scales = list(system.input_offset), list(system.input_scale)
    for i, name in enumerate(system.inputs):
        if name in ("x", "y"):
            offsets[i], scales[i] = 0.0, lens.domain_radius
        elif name in ("dx", "dy"):
            offsets[i], scales[i] = 0.0, lens.field_sine
    return tuple(offsets), tuple(scales)


def refit(system: PolySystem, lens=None, ghost="auto", wavelength_nm="auto",
          samples: int = 20000, seed: int = 0, max_draws: int = 4_000_000) -> PolySystem:
    """Least-squares refit of ``system``'s coefficients against the exact tracer.

    Args:
        system: the system (its kept terms define the model).
        lens: the lens (default: the one the system was built from).
        ghost: the path; ``"auto"`` (default) is the system's own, None the primary path.
        wavelength_nm: ``"auto"``: the system's (lambda input: drawn over 440-660 nm).
        samples: landing rays to fit to; must be at least 10x the largest output's terms.
        seed: sampling seed.
        max_draws: give up after drawing this many domain rays.

    Raises:
        FitError: too few rays land (the message gives the numbers), or an output has no
            exact counterpart.
    """
    lens = lens if lens is not None else system.info.lens
    if lens is None:
        raise OptionError("refit needs the lens (the system does not name one)")
    ghost = system.info.ghost if ghost == "auto" else ghost
    spectral = "lambda" in system.inputs
    wl = (None if spectral else system.info.wavelength_nm) if wavelength_nm == "auto" \
        else wavelength_nm
    if wl is None and not spectral:
        wl = 550.0
    if spectral:
        wl = None
    needed = MIN_SAMPLES_PER_TERM * max(system.terms_per_output, default=1)
    if samples < needed:
        raise FitError(f"refit of {system.terms} terms needs samples >= {needed} "
                       f"({MIN_SAMPLES_PER_TERM} per term of the largest output), got {samples}")
    data = landing_samples(lens, ghost, wl, samples, seed, max_draws=max_draws)
    path = "primary path" if ghost is None else f"ghost {tuple(ghost)}"
    if data.count < needed:
        raise FitError(f"refit of {path}: only {data.count} of {data.drawn} drawn rays pass the "
                       f"apertures and land on the sensor; {needed} are needed for "
                       f"{max(system.terms_per_output)} terms per output (prune first, or raise "
                       "max_draws)")
    offsets, scales = _normalisation(system, lens)
    u = (data.inputs[:, :system.n_inputs] - np.array(offsets)) / np.array(scales)
    powers = power_table(u, system.degree)
    coefs, residuals = _solve(system, powers, exact_targets(system, data), lambda m, rows: m)
    return system.with_terms(
        system.exponents, coefs, f"refit:{data.count}", input_offset=offsets,
        input_scale=scales,
        notes={"refit_samples": data.count, "refit_drawn": data.drawn,
               "refit_landing_fraction": data.landing_fraction,
               "refit_rms": tuple(residuals)})


_CHUNK = 2048  # rows of the design matrix formed at a time (kept in cache)
_MAX_GRAM_CONDITION = 1e12


def _solve(system: PolySystem, powers, targets, expand):
    """Least squares per output; outputs with the same exponents share one factorisation
    (a matrix right-hand side). ``expand(monomials, rows)`` gives the design matrix's
    columns for a slice of rows. Returns the solutions (in ``expand``'s column order) and
    each output's RMS residual."""
    groups: dict[bytes, list[int]] = {}
    for k, exps in enumerate(system.exponents):
        groups.setdefault(np.ascontiguousarray(exps).tobytes() + bytes([len(exps)]),
                          []).append(k)
    coefs: list = [None] * system.n_outputs
    residuals: list = [0.0] * system.n_outputs
    for ks in groups.values():
        m = monomial_values(powers, system.exponents[ks[0]])
        b = np.column_stack([targets[k] for k in ks])
        solution, rms = _least_squares(m, b, expand)
        for j, k in enumerate(ks):
            coefs[k], residuals[k] = solution[:, j], float(rms[j])
    return coefs, residuals


def _chunks(n: int):
    return (slice(i, min(i + _CHUNK, n)) for i in range(0, n, _CHUNK))


def _least_squares(m: np.ndarray, b: np.ndarray, expand) -> tuple[np.ndarray, np.ndarray]:
    """argmin |A x - b| with A = expand(m): the normal equations of A with unit-norm
    columns, accumulated over chunks of rows (A is never formed whole), and one step of
    iterative refinement. That is a GEMM, far faster than an SVD or QR of A and as accurate
    while cond(A)^2 stays well below 1/eps; otherwise the SVD-based ``lstsq``. Returns the
    solution and the RMS residual per column of ``b``."""
    n = len(m)
    gram, atb = None, None
    for rows in _chunks(n):
        a = expand(m[rows], rows)
        gram = a.T @ a if gram is None else gram + a.T @ a
        atb = a.T @ b[rows] if atb is None else atb + a.T @ b[rows]
    norms = np.sqrt(np.diag(gram)).copy()
    norms[norms == 0.0] = 1.0
    scaled = gram / np.outer(norms, norms)
    square = np.zeros(b.shape[1])
    if n >= len(norms) and np.linalg.cond(scaled) < _MAX_GRAM_CONDITION:
        x = np.linalg.solve(scaled, atb / norms[:, None]) / norms[:, None]
        correction = np.zeros_like(atb)
        for rows in _chunks(n):
            a = expand(m[rows], rows)
            r = b[rows] - a @ x
            correction += a.T @ r
            square += (r * r).sum(axis=0)  # the residual before the (tiny) refinement
        x = x + np.linalg.solve(scaled, correction / norms[:, None]) / norms[:, None]
    else:
        a = expand(m, slice(0, n))
        x = np.linalg.lstsq(a / norms, b, rcond=None)[0] / norms[:, None]
        square = ((a @ x - b) ** 2).sum(axis=0)
    return x, np.sqrt(square / max(n, 1))


def _chebyshev(t: np.ndarray, degree: int) -> np.ndarray:
    """Chebyshev polynomials T_0..T_degree at ``t`` (in [-1, 1]), as columns."""
    out = np.empty((len(t), degree + 1))
    out[:, 0] = 1.0
    if degree >= 1:
        out[:, 1] = t
    for j in range(2, degree + 1):
        out[:, j] = 2.0 * t * out[:, j - 1] - out[:, j - 2]
    return out


def refit_wavelengths(systems: list[PolySystem], lens=None, samples: int = 40000,
                      seed: int = 0, max_draws: int = 8_000_000,
                      spectral_degree: int = SPECTRAL_DEGREE) -> list[PolySystem]:
    """One joint refit of a path's baked kernels at several wavelengths (one structure).

    The coefficients become polynomials in wavelength (Chebyshev, degree
    ``min(spectral_degree, wavelengths - 1)``, over the kernels' wavelength span), fitted in
    one least-squares solve to ``samples`` landing rays that share one draw of pupil
    positions and directions, each at one of the kernels' wavelengths (traced in one batched
    call); then each kernel takes its wavelength's coefficients. Pooling the wavelengths
    needs a fraction of the rays of one refit per wavelength for the same accuracy.

    Args:
        systems: kernels of one path, each with a baked wavelength, all with one structure.
        samples: landing rays in all (at least 10 per unknown of the largest output).
        seed, max_draws: as :func:`refit`.
    """
    first = systems[0]
    lens = lens if lens is not None else first.info.lens
    if lens is None:
        raise OptionError("refit needs the lens (the system does not name one)")
    if "lambda" in first.inputs or any(s.info.wavelength_nm is None for s in systems):
        raise OptionError("refit_wavelengths takes kernels with a baked wavelength each")
    if any(len(s.exponents) != len(first.exponents) or not all(
            np.array_equal(a, b) for a, b in zip(s.exponents, first.exponents, strict=True))
           for s in systems[1:]):
        raise OptionError("refit_wavelengths takes kernels of one exponent structure")
    wls = np.array([s.info.wavelength_nm for s in systems], dtype=float)
    distinct = np.unique(wls)
    order = min(int(spectral_degree), len(distinct) - 1)
    needed = MIN_SAMPLES_PER_TERM * (order + 1) * max(first.terms_per_output, default=1)
    if samples < needed:
        raise FitError(f"joint refit of {first.terms} terms at {len(distinct)} wavelengths "
                       f"needs samples >= {needed}, got {samples}")
    ghost = first.info.ghost
    data = landing_samples(lens, ghost, tuple(distinct), samples, seed, max_draws=max_draws)
    path = "primary path" if ghost is None else f"ghost {tuple(ghost)}"
    if data.count < needed:
        raise FitError(f"refit of {path}: only {data.count} of {data.drawn} drawn rays pass the "
                       f"apertures and land on the sensor; {needed} are needed for "
                       f"{max(first.terms_per_output)} terms per output at {order + 1} "
                       "wavelength terms (prune first, or raise max_draws)")
    lo, hi = float(distinct[0]), float(distinct[-1])
    half = 0.5 * (hi - lo) if hi > lo else 1.0

    def t_of(w):
        return (np.asarray(w, dtype=float) - 0.5 * (lo + hi)) / half

    offsets, scales = _normalisation(first, lens)
    u = (data.inputs[:, :first.n_inputs] - np.array(offsets)) / np.array(scales)
    cheb = _chebyshev(t_of(data.inputs[:, first.n_inputs]), order)

    def expand(m, rows):
        return (m[:, :, None] * cheb[rows, None, :]).reshape(len(m), -1)

    solutions, residuals = _solve(first, power_table(u, first.degree),
                                  exact_targets(first, data), expand)
    out = []
    for system, w in zip(systems, wls, strict=True):
        at = _chebyshev(t_of([w]), order)[0]
        coefs = [sol.reshape(-1, order + 1) @ at for sol in solutions]
        out.append(system.with_terms(
            system.exponents, coefs, f"refit:{data.count}/{len(distinct)}wl",
            input_offset=offsets, input_scale=scales,
            notes={"refit_samples": data.count, "refit_drawn": data.drawn,
                   "refit_landing_fraction": data.landing_fraction,
                   "refit_rms": tuple(residuals), "refit_wavelengths": len(distinct),
                   "refit_spectral_degree": order}))
    return out


def _samples_option(value: str) -> dict:
    if not value:
        return {}
    try:
        return {"samples": int(value)}
    except ValueError:
        raise OptionError(f"refit[:SAMPLES] needs an integer, got {value!r}") from None


@register_pass("refit", "refit[:N] least-squares fit to N exact landing rays", _samples_option)
def _refit_pass(system, *, lens=None, samples=20000):
    return refit(system, lens, samples=samples)
