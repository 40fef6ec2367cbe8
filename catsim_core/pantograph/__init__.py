"""Pantograph models: the linear :class:`PantographModel` the steppers use, and the models that build it.

- :mod:`.model`: the generic linear pantograph (matrices, load vectors, contact elements, stoppers);
- :mod:`.lumped`: the n-mass chain of EN 50318 (one collector strip of real width);
- :mod:`.frame3d`: a 3D beam-element pantograph with linkage, panhead, strips, horns and stoppers.
"""

from catsim_core.pantograph.frame3d import Frame3DParams, build_frame3d, bundled_frame3d, load_frame3d
from catsim_core.pantograph.lumped import build_pantograph
from catsim_core.pantograph.model import HORN, STRIP, PantographModel

__all__ = ["HORN", "STRIP", "Frame3DParams", "PantographModel", "build_frame3d", "build_pantograph",
           "bundled_frame3d", "load_frame3d"]
