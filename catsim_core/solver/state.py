"""The small mutable state of a run, and the per-step inputs that drive it.

A :class:`State` holds only what the next step needs: the kinematics of line and pantographs, the states of
the piecewise laws (contact pairs, slack droppers, stoppers), the counters, and the right-hand side the last
update prepared for the next step. What a user reads (forces, heights, gaps) is computed from a state by
:func:`catsim_core.solver.outputs.outputs`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

Pose = tuple[float, float, float, float, float]
"""The parts of a base motion that place the collector strip: dx, dy (m), roll, pitch, yaw (rad)."""

NO_POSE: Pose = (0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass
class PantographInputs:
    """Per-step inputs of one pantograph: extra lift and the base motion relative to its nominal path.

    Attributes (SI; track axes X running, Y lateral, Z vertical; angles right-handed about X, Y, Z)
    ----------------------------------------------------------------------------------------------
    lift_N : float
        Aerodynamic lift added to the static uplift (and to the scenario's lift law).
    base_dx_m, base_dy_m, base_dz_m : float
        Displacement of the pantograph base point (car body roof).
    base_vz_m_s : float
        Vertical velocity of the base point; it drives the base damper. The other velocities do not enter
        the lumped model (their effect on the strip is kinematic and taken from the positions).
    base_roll_rad, base_pitch_rad, base_yaw_rad : float
        Rotation of the base, applied as ``Rz(yaw) Ry(pitch) Rx(roll)``: it moves the panhead by the
        rotation of the lever from the base point to the head and tilts or turns the collector strip.
    """

    lift_N: float = 0.0
    base_dx_m: float = 0.0
    base_dy_m: float = 0.0
    base_dz_m: float = 0.0
    base_vz_m_s: float = 0.0
    base_roll_rad: float = 0.0
    base_pitch_rad: float = 0.0
    base_yaw_rad: float = 0.0

    def pose(self) -> Pose:
        """The parts of the input that place the collector strip: dx, dy, roll, pitch, yaw."""
        return (self.base_dx_m, self.base_dy_m, self.base_roll_rad, self.base_pitch_rad, self.base_yaw_rad)


PairKey = tuple[int, int, int]
"""A contact pair's identity: (pantograph, OCL, panhead part), all 0-based indices."""


@dataclass(frozen=True, slots=True)
class PairState:
    """The law state of one contact pair at the end of a step, and where it acted.

    Attributes
    ----------
    in_contact, penetrating : bool
        The penalty law's state: in contact (alpha acts), and moving into the wire (beta acts).
    force_N : float
        Contact force (N, >= 0).
    gap_m : float
        Wire minus strip along the normal at the end of the step (m; negative: penetration).
    element : int
        Contact-wire element (index into the line system's wire arrays).
    s : float
        Position on it (0..1).
    normal : ndarray (3,)
        Unit contact normal, strip to wire, global axes.
    local_m_N : float
        The wire's deflection inside the element per unit force that nodal values cannot show, the element
        mean of a taut string's kink (m/N; ``LineSystem.contact_local_compliance``).
    """

    in_contact: bool
    penetrating: bool
    force_N: float
    gap_m: float
    element: int
    s: float
    normal: np.ndarray
    local_m_N: float


@dataclass
class State:
    """Kinematics, law states and counters of a run at step ``step`` (time ``step * dt``).

    The stepper updates the arrays in place: to change a state by hand, assign new arrays (``st.u = u``)
    and set ``predictor_ready = False``. :meth:`copy` gives an independent state.

    Attributes
    ----------
    step : int
    u, v, a : ndarray (n,)
        Line displacement (from static, m), velocity, acceleration.
    ks_u, ks_v, ks_a : ndarray (n,)
        ``K_s u``, ``K_s v``, ``K_s a`` with the structural stiffness ``K_s``: carried along so that the
        stiffness-proportional damping needs no sparse product per step (each follows from the solved
        equation and the Newmark relations).
    q, qd, qdd : list of ndarray
        Pantograph displacement, velocity, acceleration (from the static position), per pantograph.
    slack : ndarray (n_d,) bool
        Dropper clamps that are slack.
    pairs : dict of PairKey -> PairState
        Contact pairs of the last step, in the order the step solved them.
    stoppers : list of ndarray (n_s,) bool
        Engaged stoppers of each pantograph.
    poses : list of Pose
        The base poses of the last step (the next step's change of pose is approach, not penetration).
    head_reference_m : ndarray (n_p,)
        Height of each panhead reference point above rail in the pantograph's static position (q = 0),
        fixed at the start of the run (m).
    counters : dict of str -> int
        Active-set iterations, dropper retries, ... (``summary.json`` ``run.counters``).
    rhs : ndarray (n,)
        The state's right-hand-side array: the next step forms its Newmark predictor here, solves with it
        and the update forms the following predictor in it.
    predictor_ready : bool
        Whether ``rhs`` holds the Newmark predictor of these ``u, v, a`` (formed by the last update); the
        next step consumes it.
    """

    step: int
    u: np.ndarray
    v: np.ndarray
    a: np.ndarray
    ks_u: np.ndarray
    ks_v: np.ndarray
    ks_a: np.ndarray
    q: list[np.ndarray]
    qd: list[np.ndarray]
    qdd: list[np.ndarray]
    slack: np.ndarray
    pairs: dict[PairKey, PairState]
    stoppers: list[np.ndarray]
    poses: list[Pose]
    head_reference_m: np.ndarray
    counters: dict[str, int] = field(default_factory=dict)
    rhs: np.ndarray = field(default_factory=lambda: np.zeros(0))
    predictor_ready: bool = False

    SAVED = ("step", "u", "v", "a", "ks_u", "ks_v", "ks_a", "q", "qd", "qdd", "slack", "pairs", "stoppers",
             "poses", "head_reference_m", "counters")
    """The fields that define a state (what an FMU saves); ``rhs`` and ``predictor_ready`` are re-formed."""

    def __post_init__(self) -> None:
        if len(self.rhs) != len(self.u):
            self.rhs = np.empty(len(self.u))
            self.predictor_ready = False

    def copy(self) -> State:
        """An independent state; it forms its next predictor afresh (the same numbers, see
        :meth:`catsim_core.solver.kernels.LineKernels.update`)."""
        return State(
            self.step, self.u.copy(), self.v.copy(), self.a.copy(), self.ks_u.copy(), self.ks_v.copy(),
            self.ks_a.copy(), [x.copy() for x in self.q], [x.copy() for x in self.qd],
            [x.copy() for x in self.qdd], self.slack.copy(), dict(self.pairs), [x.copy() for x in self.stoppers],
            list(self.poses), self.head_reference_m.copy(), dict(self.counters))

    def saved(self) -> dict:
        """The defining fields as plain data (arrays, lists, tuples, dicts; references, not copies): what an
        FMU state file holds. :meth:`from_saved` rebuilds the state."""
        data = {name: getattr(self, name) for name in self.SAVED}
        data["pairs"] = {k: (p.in_contact, p.penetrating, p.force_N, p.gap_m, p.element, p.s, p.normal, p.local_m_N)
                         for k, p in self.pairs.items()}
        return data

    @classmethod
    def from_saved(cls, data: dict) -> State:
        """The state of :meth:`saved`'s data (a copy)."""
        fields_ = dict(data)
        # poses are tuples of floats (they key the panhead frame cache): a state file may hold lists
        fields_["poses"] = [tuple(float(x) for x in p) for p in data["poses"]]
        fields_["pairs"] = {tuple(k): PairState(bool(v[0]), bool(v[1]), float(v[2]), float(v[3]), int(v[4]),
                                                float(v[5]), np.asarray(v[6], float), float(v[7]))
                            for k, v in data["pairs"].items()}
        return cls(**fields_).copy()
