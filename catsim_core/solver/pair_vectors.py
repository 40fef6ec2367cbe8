"""A contact pair's vectors for its step: on the pantograph the load vector ``a`` of a unit force along the
pair's normal and ``b = S_p^-1 a``, on the line the load vector ``w`` of that force on the wire and its window
``z = F^-1 w`` (stage 3 of the step, :mod:`catsim_core.solver.linearized`).

Step by step that is five Python-level calls a pair, each cheap, together 50 us a step on EN 50318 and 96 us
on the crossing (its two pairs) inside the stepping loop, where the line's passes have just pushed the
interpreter's objects out of the caches (measured by leaving them out). With the compiled
kernels, the two-sided factor and the contact on the beam's cubic, two compiled calls make the same numbers
(:func:`~catsim_core.solver._compiled.pantograph_point_response`,
:func:`~catsim_core.solver._compiled.cubic_load_window`); ``tests/test_pantograph_step.py`` holds the two ways
equal bit for bit.
"""

from __future__ import annotations

import numpy as np

from catsim_core.solver.condensation import LineCondensation
from catsim_core.solver.kernels import LineKernels
from catsim_core.solver.pantographs import PantographOperators
from catsim_core.solver.search import Pair
from catsim_core.solver.system import System


class PairVectors:
    """The vectors of the contact pairs of a system's steps (see module docstring).

    Attributes
    ----------
    fused : tuple or None
        What the two compiled calls take besides the pair (the kernels, each pantograph's node DOFs and contact
        elements, the cubic's arrays, the factor and the window length); None where they do not apply (numpy
        kernels, the one-sided factor, contact on the chords): the step-by-step path then.
    """

    def __init__(self, system: System, kernels: LineKernels, condensation: LineCondensation,
                 pantographs: PantographOperators):
        self.system, self.condensation, self.pantographs = system, condensation, pantographs
        line = system.line
        self.fused: tuple | None = None
        if kernels.kind == "compiled" and kernels.twisted is not None and line.wire_shape is not None \
                and line.compiled_points:
            from catsim_core.solver import _compiled

            pans = tuple((np.ascontiguousarray(p.model.node_dofs, np.int64),
                          np.ascontiguousarray(p.model.elements, np.int64)) for p in system.pantographs)
            self.fused = (_compiled.pantograph_point_response, _compiled.cubic_load_window, pans,
                          line.cubic_load_arrays, kernels.compiled_factor, condensation.window)

    def of(self, i: int, pair: Pair, rot: np.ndarray) -> tuple:
        """The vectors of ``pair`` on pantograph ``i`` whose head frame has the rotation ``rot`` (3, 3).

        Returns
        -------
        a, b : ndarray (n_q,)
            The pantograph's load vector per unit contact force and ``S_p^-1 a``.
        dofs, w : ndarray (k,)
            The line's load vector (:meth:`LineSystem.contact_element_vector`).
        start : int
        z : ndarray (window,)
            ``F^-1 w`` on its window from ``start`` (:meth:`LineCondensation.forward_window`).
        """
        direction = rot.T @ pair.normal  # the normal in the pantograph's frame
        if self.fused is not None:
            kernel_p, kernel_l, pan_arrays, line_arrays, fac, window = self.fused
            a, b = kernel_p(*pan_arrays[i], self.pantographs.s_inv_t[i], pair.pan_element, pair.r, direction)
            dofs, w, start, z = kernel_l(*line_arrays, pair.element, pair.s, pair.normal, fac, window)
            return a, b, dofs, w, start, z
        pan = self.system.pantographs[i].model
        # the panhead point's load vector touches at most six DOFs: S_p^-1 a from their rows, added one by one
        # as the compiled call adds them (a matrix product may sum them otherwise, a few units in the last place)
        p_dofs, p_w = pan.point_load(pair.pan_element, pair.r, direction)
        a = np.bincount(p_dofs, p_w, minlength=pan.n_dof)
        rows = self.pantographs.s_inv_t[i]
        b = np.zeros(pan.n_dof)
        for dof, weight in zip(p_dofs.tolist(), p_w.tolist()):
            b += weight * rows[dof]
        dofs, w = self.system.line.contact_element_vector(pair.element, pair.s, pair.normal)
        start, z = self.condensation.forward_window(dofs, w)
        return a, b, dofs, w, start, z
