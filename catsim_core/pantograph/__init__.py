"""Pantograph models: the linear :class:`PantographModel` the steppers use, and the models that build it.

- :mod:`.model`: the generic linear pantograph (matrices, load vectors, contact elements, stoppers);
- :mod:`.lumped`: the n-mass chain of EN 50318 (one collector strip of real width);
- :mod:`.frame3d`: a 3D beam-element pantograph with linkage, panhead, strips, horns and stoppers;
- :mod:`.frf`: frequency response and apparent mass at the panhead, for any of them.
"""

from pathlib import Path

from catsim_core.pantograph.frame3d import Frame3DParams, build_frame3d, bundled_frame3d, load_frame3d
from catsim_core.pantograph.lumped import build_pantograph as build_lumped
from catsim_core.pantograph.model import HORN, STRIP, PantographModel
from catsim_core.scenario import PantographParams

__all__ = ["HORN", "STRIP", "Frame3DParams", "PantographModel", "build_frame3d", "build_lumped",
           "build_pantograph", "bundled_frame3d", "load_frame3d"]


def build_pantograph(p: PantographParams) -> PantographModel:
    """The pantograph model a scenario's ``[[pantographs]]`` table asks for."""
    if p.model == "lumped":
        return build_lumped(p)
    source = Path(p.frame3d) if p.frame3d.endswith(".toml") else bundled_frame3d(p.frame3d)
    return build_frame3d(load_frame3d(source), static_uplift_N=p.static_uplift_N, name=p.name)
