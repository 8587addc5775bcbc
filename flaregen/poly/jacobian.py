"""The Jacobian outputs of a system: derivatives of its sensor position by its entrance
position, as polynomials (exact derivatives of the kernel's own polynomials).

Takes a PolySystem with inputs ``x, y, ...`` and outputs ``x, y, ...``; returns the same
system with four more outputs ``jac_xx, jac_xy, jac_yx, jac_yy`` (d x_out / d x_in, ...; see
:mod:`flaregen.outputs`). The raster renderer turns them into the irradiance
(1 / |det J|) at each grid vertex. Inputs normalised as u = (X - offset) / scale
differentiate with the factor 1 / scale.
"""

from __future__ import annotations

import numpy as np

from ..errors import OptionError
from ..outputs import OutputSpec, Role
from .system import PolySystem

__all__ = ["with_jacobian"]


def _derivative(exps: np.ndarray, coefs: np.ndarray, v: int, scale: float):
    take = exps[:, v] > 0
    lowered = exps[take].copy()
    lowered[:, v] -= 1
    return lowered, coefs[take] * exps[take, v] / scale


def with_jacobian(system: PolySystem) -> PolySystem:
    """``system`` with the four Jacobian outputs appended."""
    for name in ("x", "y"):
        if name not in system.inputs or name not in system.outputs:
            raise OptionError(f"the Jacobian needs inputs and outputs x, y; the system has "
                              f"{system.inputs} -> {system.outputs}")
    exps, coefs = list(system.exponents), list(system.coefficients)
    names, roles = list(system.outputs), list(system.roles)
    for i, out in enumerate(("x", "y")):
        k = system.output_index(out)
        for j, var in enumerate(("x", "y")):
            v = system.inputs.index(var)
            e, c = _derivative(system.exponents[k], system.coefficients[k], v,
                               system.input_scale[v])
            exps.append(e)
            coefs.append(c)
            roles.append(OutputSpec(Role.JACOBIAN, 2 * i + j))
            names.append(roles[-1].name)
    return PolySystem(system.inputs, tuple(names), tuple(exps), tuple(coefs),
                      system.input_offset, system.input_scale, system.info, tuple(roles))
