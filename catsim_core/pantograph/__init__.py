"""Pantograph models: the linear :class:`PantographModel` the steppers use, and the models that build it.

- :mod:`.model`: the generic linear pantograph (matrices, load vectors, contact elements, stoppers);
- :mod:`.lumped`: the n-mass chain of EN 50318 (one collector strip of real width);
- :mod:`.frame3d`: a 3D beam-element pantograph with linkage, panhead, strips, horns and stoppers.
"""

from catsim_core.pantograph.lumped import build_pantograph
from catsim_core.pantograph.model import HORN, STRIP, PantographModel

__all__ = ["HORN", "STRIP", "PantographModel", "build_pantograph"]
