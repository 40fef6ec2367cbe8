"""Static elasticity of the line: contact wire uplift per unit upward force, along a span.

The elasticity ``e(x) = w(x) / F`` is the static uplift at ``x`` under a vertical force ``F`` applied there.
Its variation along the span (high at mid-span, low at the supports) drives the span-period fluctuation of
the contact force. It is computed with the tangent stiffness of the static state and all droppers taut,
i.e. for a small force; a large force slackens the droppers near it and the line is then softer.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as spla

from catsim_core.model import Model


def elasticity_along_span(model: Model, span: int | None = None, spacing_m: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Elasticity at contact wire nodes of one span.

    Parameters
    ----------
    model : Model
    span : int, optional
        0-based span index; default: the central span.
    spacing_m : float
        Distance between evaluated points (m); nodes nearest to the points are used.

    Returns
    -------
    x_m : ndarray (k,)
        Positions along the line (m).
    elasticity_m_N : ndarray (k,)
        Static uplift per unit upward force (m/N).
    """
    line = model.scenario.main_line
    if span is None:
        span = line.n_spans // 2
    x0 = span * line.span_length_m
    targets = x0 + np.arange(0.0, line.span_length_m + 1e-9, spacing_m)
    stations = np.unique(np.clip(np.searchsorted(model.contact_x_m, targets - 1e-9), 0, len(model.contact_x_m) - 1))
    lu = spla.splu((model.k_struct + model.clamp_stiffness()).tocsc())
    dofs = model.contact_dofs[stations, 2]
    free = dofs >= 0
    rhs = np.zeros((model.n, int(free.sum())))
    rhs[dofs[free], np.arange(int(free.sum()))] = 1.0
    sol = lu.solve(rhs)
    e = np.zeros(len(stations))
    e[free] = sol[dofs[free], np.arange(int(free.sum()))]
    return model.contact_x_m[stations], e
