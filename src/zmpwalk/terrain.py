"""The ground a walking controller plans on: height and normal at (x, y) (pure numpy).

The scenario's ``[terrain]`` (README) tilts the floor about the world's y axis by
``slope`` (uphill along +x) and raises it by ``step_height`` beyond ``step_x``, measured along
the slope (:func:`zmpwalk.robot._apply_terrain` builds the same shape in MuJoCo). In the slope's
frame (u along the surface, w along its normal) the surface is w = 0 before the edge and
w = step_height after it; in the world

    z(x) = x tan θ + w / cos θ,        n = (−sin θ, 0, cos θ),

with w = step_height where u = (x + w sin θ) / cos θ lies beyond step_x. The controller reads
the ground under each footstep, the soles' pitch and the ZMP plane's height from here; it does
not see MuJoCo's geoms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["Terrain"]


@dataclass(frozen=True)
class Terrain:
    """A plane of slope ``slope`` [rad] through (0, 0, ``base``) with a step of
    ``step_height`` [m] whose edge lies ``step_x`` [m] along the slope from the origin.

    ``base`` lets flat ground sit where the feet stand (the controller's ground height).
    """

    slope: float = 0.0
    step_height: float = 0.0
    step_x: float = 1.0
    base: float = 0.0

    @classmethod
    def from_config(cls, config, base: float = 0.0) -> Terrain:
        """From a scenario's ``terrain`` section (``slope`` in degrees) or None (flat)."""
        if config is None:
            return cls(base=base)
        return cls(
            slope=math.radians(float(config.slope)),
            step_height=float(config.step_height),
            step_x=float(config.step_x),
            base=base,
        )

    @property
    def flat(self) -> bool:
        """Whether the ground is one horizontal plane."""
        return self.slope == 0.0 and self.step_height == 0.0

    @property
    def pitch(self) -> float:
        """The sole's rotation about the world's y axis that lies it on the slope [rad]
        (negative uphill along +x: the toe is raised)."""
        return -self.slope

    def height(self, x: ArrayLike, y: ArrayLike | None = None) -> NDArray[np.float64] | float:
        """Ground height [m] at x (and y, which the terrain does not depend on)."""
        xs = np.asarray(x, dtype=float)
        c, s = math.cos(self.slope), math.sin(self.slope)
        w = np.where((xs + self.step_height * s) / c > self.step_x, self.step_height, 0.0)
        z = self.base + xs * math.tan(self.slope) + w / c
        return float(z) if z.ndim == 0 else z

    def crosses_step(self, x0: float, step) -> bool:
        """Whether a swing from x0 [m] to the footstep ``step`` passes over the step's edge."""
        if self.step_height == 0.0:
            return False
        edge = self.step_x * math.cos(self.slope)  # the edge's x on the lower surface
        return (min(x0, step.position[0]) < edge) != (max(x0, step.position[0]) < edge)

    def normal(self, x: ArrayLike = 0.0, y: ArrayLike | None = None) -> NDArray[np.float64]:
        """(3,) the upward unit normal of the ground (the same everywhere off the riser)."""
        return np.array([-math.sin(self.slope), 0.0, math.cos(self.slope)])

    def sole_rotation(self, yaw: float) -> NDArray[np.float64]:
        """(3, 3) a sole lying on the ground with heading ``yaw`` [rad]: R_y(pitch) R_z(yaw)."""
        c, s = math.cos(yaw), math.sin(yaw)
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        return ry @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
