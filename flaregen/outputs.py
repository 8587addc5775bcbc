"""The one naming module of kernel outputs: typed descriptors and the names built from them.

A render kernel's outputs are, in order: the ray on the sensor (``x, y, dx, dy``), the ray's
position at each crossing of the aperture stop (``stop{k}_x, stop{k}_y``), the squared hit
radius at the rims that vignette the path (``rim{e}_r2``, e the event index on the path, in
mm^2), optionally the cosine of the angle of incidence at each reflection of a ghost
(``cos{e}``, e the event index, in [0, 1]; the renderer's angle-dependent coatings read it),
and optionally the Jacobian of the sensor position with respect to the entrance position
(``jac_xx = dx_out/dx_in, jac_xy, jac_yx, jac_yy``). :func:`render_outputs` builds
the descriptors; every consumer (transfer, refit, the renderer's column layout) reads the
descriptors, and names are only ever made from them, never parsed.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

__all__ = ["JACOBIAN", "OutputSpec", "Role", "default_roles", "render_outputs"]


class Role(Enum):
    X = "x"
    Y = "y"
    DX = "dx"
    DY = "dy"
    STOP_X = "stop_x"
    STOP_Y = "stop_y"
    RIM_R2 = "rim_r2"
    COS_I = "cos_i"
    JACOBIAN = "jacobian"


JACOBIAN = ("xx", "xy", "yx", "yy")  # d(x or y out) / d(x or y in), row-major


@dataclass(frozen=True)
class OutputSpec:
    """One output: its role, the stop crossing / path event / Jacobian entry it belongs to,
    and its unit."""

    role: Role
    index: int = 0

    @property
    def name(self) -> str:
        if self.role in (Role.X, Role.Y, Role.DX, Role.DY):
            return self.role.value
        if self.role is Role.STOP_X:
            return f"stop{self.index}_x"
        if self.role is Role.STOP_Y:
            return f"stop{self.index}_y"
        if self.role is Role.RIM_R2:
            return f"rim{self.index}_r2"
        if self.role is Role.COS_I:
            return f"cos{self.index}"
        return f"jac_{JACOBIAN[self.index]}"

    @property
    def unit(self) -> str:
        units = {Role.DX: "1", Role.DY: "1", Role.RIM_R2: "mm2", Role.COS_I: "1",
                 Role.JACOBIAN: "1"}
        return units.get(self.role, "mm")

    @property
    def is_x_like(self) -> bool:
        """Odd in (x, dx) and even in (y, dy) for a rotationally symmetric lens."""
        return self.role in (Role.X, Role.DX, Role.STOP_X)

    @property
    def is_y_like(self) -> bool:
        return self.role in (Role.Y, Role.DY, Role.STOP_Y)

    @property
    def parity(self) -> tuple[bool, bool]:
        """Whether the output is odd in (x, dx) and whether in (y, dy), for a rotationally
        symmetric lens (mirror symmetry in x and in y): x-like outputs odd in x, y-like odd
        in y, squared radii and cosines even in both, and the Jacobian's entries as the
        derivatives of x and y by x and y are (d x / d y odd in both)."""
        if self.role is Role.JACOBIAN:
            return (self.index in (1, 2),) * 2
        return self.is_x_like, self.is_y_like


def render_outputs(n_stops: int, rims=(), jacobian: bool = False,
                   incidence=()) -> tuple[OutputSpec, ...]:
    """The outputs of a path's kernel, in order (see the module docstring); ``incidence``
    lists the events (reflections) whose incidence cosine to output."""
    specs = [OutputSpec(Role.X), OutputSpec(Role.Y), OutputSpec(Role.DX), OutputSpec(Role.DY)]
    for k in range(n_stops):
        specs += [OutputSpec(Role.STOP_X, k), OutputSpec(Role.STOP_Y, k)]
    specs += [OutputSpec(Role.RIM_R2, int(e)) for e in rims]
    specs += [OutputSpec(Role.COS_I, int(e)) for e in incidence]
    if jacobian:
        specs += [OutputSpec(Role.JACOBIAN, i) for i in range(4)]
    return tuple(specs)


def default_roles(names) -> tuple[OutputSpec | None, ...]:
    """Roles of outputs named only ``x, y, dx, dy`` (a system no lens made); None for any
    other output, whose meaning only its maker knows."""
    plain = {r.value: OutputSpec(r) for r in (Role.X, Role.Y, Role.DX, Role.DY)}
    return tuple(plain.get(n) for n in names)
