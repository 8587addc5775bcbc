"""Refit: least-squares coefficients of a system's kept terms against the exact tracer.

Takes a PolySystem and its lens (path and wavelength default to the system's own); returns the
same terms with new coefficients that minimise the squared error to exact-tracer samples of
the same path over the domain: rays that pass every aperture and the stop and land on the
sensor, drawn until there are ``samples`` of them. The inputs are normalised to the domain
(x, y by the entrance radius, dx, dy by sin(field); lambda keeps its 550 / 110 nm scaling), so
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

__all__ = ["MIN_SAMPLES_PER_TERM", "refit"]

MIN_SAMPLES_PER_TERM = 10


def _targets(system: PolySystem, data) -> list[np.ndarray]:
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
            offsets[i], scales[i] = 0.0, lens.entrance_radius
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
    coefs, residuals = [], []
    for exps, target in zip(system.exponents, _targets(system, data), strict=True):
        a = monomial_values(powers, exps)
        norms = np.linalg.norm(a, axis=0)
        norms[norms == 0.0] = 1.0
        solution = np.linalg.lstsq(a / norms, target, rcond=None)[0] / norms
        coefs.append(solution)
        residuals.append(float(np.sqrt(np.mean((a @ solution - target) ** 2))))
    return system.with_terms(
        system.exponents, coefs, f"refit:{data.count}", input_offset=offsets,
        input_scale=scales,
        notes={"refit_samples": data.count, "refit_drawn": data.drawn,
               "refit_landing_fraction": data.landing_fraction,
               "refit_rms": tuple(residuals)})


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
