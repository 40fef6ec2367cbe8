"""Geometrically nonlinear static equilibrium by Newton-Raphson, with slack dropper clamps.

Solves ``f_elements(u) + f_external = 0`` on the free DOFs. Clamp springs flagged ``slack_z`` are
tension-only: after each converged solve the clamps whose vertical force went negative are set slack
(and clamps that pull again are re-engaged), and the solve is repeated until the set settles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from catsim_core.fem.model import BeamOperators, Structure, element_forces, spring_clamp_forces, tangent_stiffness
from catsim_core.solver.errors import StaticConvergenceError


@dataclass(frozen=True)
class StaticSolution:
    """Result of a static solve.

    Attributes
    ----------
    u : ndarray (n_dof,)
        Displacement from the reference configuration (m, rad).
    slack : ndarray (n_springs,) bool
        Clamp springs that are slack at equilibrium.
    iterations : int
        Newton iterations in all.
    residual_N : float
        Largest out-of-balance force on a free DOF at the end (N).
    """

    u: np.ndarray
    slack: np.ndarray
    iterations: int
    residual_N: float


def static_equilibrium(
    structure: Structure,
    ops: BeamOperators,
    *,
    load_N: np.ndarray | None = None,
    u0: np.ndarray | None = None,
    tolerance_N: float = 1e-4,
    max_iterations: int = 50,
) -> StaticSolution:
    """Find the static equilibrium (see module docstring).

    Parameters
    ----------
    load_N : ndarray (n_dof,), optional
        Extra nodal load on top of the structure's external load (e.g. a test force).
    u0 : ndarray (n_dof,), optional
        Starting displacement; default zero (the design configuration).
    tolerance_N : float
        Stop when the largest out-of-balance force on a free DOF is below this.
    """
    free = structure.free_dofs()
    u = np.zeros(structure.n_dof) if u0 is None else u0.copy()
    f_ext = structure.external_load_N if load_N is None else structure.external_load_N + load_N
    slack = np.zeros(len(structure.springs.node_a), bool)
    total = 0
    for _ in range(len(slack) + 2):
        for it in range(max_iterations):
            r = element_forces(structure, ops, u, slack) + f_ext
            res = float(np.max(np.abs(r[free]))) if len(free) else 0.0
            if res < tolerance_N:
                break
            k = tangent_stiffness(structure, ops, u, slack)[free][:, free].tocsc()
            u[free] += spla.spsolve(k, r[free])
            total += 1
        else:
            raise StaticConvergenceError(
                f"static equilibrium not reached in {max_iterations} Newton iterations "
                f"(largest residual {res:.3g} N)"
            )
        tension = spring_clamp_forces(structure.springs, u)
        new_slack = structure.springs.slack_z & (tension < 0.0)
        if np.array_equal(new_slack, slack):
            return StaticSolution(u, slack, total, res)
        slack = new_slack
    raise StaticConvergenceError("the set of slack droppers does not settle in the static solve")
