"""CarBody: a mock vehicle-dynamics FMU giving the roof motion at the pantograph base.

A rigid car body on its secondary suspension, excited by a vertical track irregularity, in small motions.
It is a stand-in for a user's vehicle model, to show the coupling to CatenaryPantograph; its numbers are
plausible for a high-speed coach, not taken from a particular vehicle.

Equations
---------
Generalised coordinates: bounce ``z`` (up), pitch ``theta`` and roll ``phi`` of the body about its centre of
gravity (right-handed about the lateral Y and running X axes; positive pitch lowers the front). Four
suspension points at ``(x_i, y_i) = (+-a, +-b)`` each have a vertical spring ``k`` and damper ``c`` to the
track. The suspension point moves by ``w_i = z - x_i theta + y_i phi``, the track under it by
``r_i = f(s_i) (p(s_i) + sign(y_i) l(s_i) / 2)`` with ``s_i = s + x_i`` and the body centre at
``s = s_p0 - x_p + V t``::

    p(s) = A_v [sin(2 pi s / L_v) + 0.5 sin(2 pi s / (0.27 L_v) + 1)]     vertical profile
    l(s) = A_c sin(2 pi s / L_c)                                        cross level (left minus right rail)
    f(s) = smoothstep((s - s_0) / L_f)          fade-in from the front bogie's start s_0: the body starts at rest

    m  z''     + 4 c z'            + 4 k z            = sum_i (k r_i + c r_i')
    J_y theta'' + 4 c a^2 theta'   + 4 k a^2 theta    = -sum_i x_i (k r_i + c r_i')
    J_x phi''  + 4 c b^2 phi'      + 4 k b^2 phi      = sum_i y_i (k r_i + c r_i')

(uncoupled, since the suspension is symmetric). Each is integrated with the Newmark average-acceleration
rule (beta = 1/4, gamma = 1/2: unconditionally stable, second order) on the fixed grid ``t_n = t0 + n dt``.
The body has no inputs, so its motion is computed ahead in blocks of ``BLOCK_STEPS`` steps (the same steps,
so the same numbers): one burst of work per block instead of a little on every ``fmi2DoStep``, which in a
co-simulation would find the processor's caches emptied by the other FMUs' steps.

The pantograph base point, ``x_p`` ahead of and ``h_r`` above the centre of gravity, moves by the rigid-body
rotation (linearised): ``dx = h_r theta``, ``dy = -h_r phi``, ``dz = z - x_p theta``,
``vz = z' - x_p theta'``, roll ``phi``, pitch ``theta``, yaw 0. These are the inputs CatenaryPantograph wants.

The physics is in plain functions of :class:`CarBodyParameters` and the :class:`CarBodySystem` they give
(:func:`car_body_system`, :func:`track`, :func:`suspension_forces`, :func:`initial_state`,
:func:`newmark_step`, :func:`states_ahead`, :func:`roof_motion`); the slave :class:`CarBody` copies the
parameters in and the outputs out, and the FMI machinery is catsim_fmi_common's. With the start values the
natural frequencies are ``sqrt(4 k / m)`` = 5.48 rad/s (bounce), ``sqrt(4 k a^2 / J_y)`` = 6.78 rad/s (pitch)
and ``sqrt(4 k b^2 / J_x)`` = 3.46 rad/s (roll); tests/test_cosim_example_physics.py checks the free motion
and the steady response to the track against their closed forms.
"""

from __future__ import annotations

from catsim_pythonfmu_defects import balance_pythonfmu_import, release_pythonfmu_at_exit

release_pythonfmu_at_exit()  # first: an instantiation the host check refuses leaves pythonfmu's state too;
# pythonfmu runs this source again at every fmi2Instantiate, so it is registered (last) each time

from catsim_fmu_requirements import check_host

check_host("CarBody", packages=(("numpy", "1.26"),))  # before any third-party import

import math
from dataclasses import dataclass

from catsim_fmi_common import CatsimSlave, VarSpec

balance_pythonfmu_import(globals(), locals())

_P = "parameter"
VARIABLES: tuple[VarSpec, ...] = (
    VarSpec("train_speed", "Real", _P, "train speed V (m/s)", unit="m/s", start=300.0 / 3.6, min=0.0),
    VarSpec("pantograph_start_position", "Real", _P, "position of the pantograph along the line at t = 0 (m)",
            unit="m", start=30.0),
    VarSpec("mass", "Real", _P, "car body mass m (kg)", unit="kg", start=40000.0, min=0.0, min_exclusive=True),
    VarSpec("pitch_inertia", "Real", _P, "car body pitch inertia J_y (kg m^2)", unit="kg.m2", start=2.0e6, min=0.0,
            min_exclusive=True),
    VarSpec("roll_inertia", "Real", _P, "car body roll inertia J_x (kg m^2)", unit="kg.m2", start=1.0e5, min=0.0,
            min_exclusive=True),
    VarSpec("bogie_half_distance", "Real", _P, "half distance a between the bogie centres (m)", unit="m",
            start=8.75, min=0.0, min_exclusive=True),
    VarSpec("spring_half_spacing", "Real", _P, "half lateral spacing b of the secondary springs (m)", unit="m",
            start=1.0, min=0.0, min_exclusive=True),
    VarSpec("spring_stiffness", "Real", _P, "vertical stiffness k of one secondary spring (N/m)", unit="N/m",
            start=3.0e5, min=0.0, min_exclusive=True),
    VarSpec("damper_damping", "Real", _P, "vertical damping c of one secondary damper (N s/m)", unit="N.s/m",
            start=2.0e4, min=0.0),
    VarSpec("pantograph_x", "Real", _P, "pantograph base ahead of the centre of gravity x_p (m)", unit="m",
            start=6.0),
    VarSpec("roof_height", "Real", _P, "pantograph base above the centre of gravity h_r (m)", unit="m",
            start=2.0),
    VarSpec("vertical_amplitude", "Real", _P, "amplitude A_v of the vertical track profile (m)", unit="m",
            start=3.0e-3),
    VarSpec("vertical_wavelength", "Real", _P, "main wavelength L_v of the vertical track profile (m)",
            unit="m", start=40.0, min=0.0, min_exclusive=True),
    VarSpec("cross_level_amplitude", "Real", _P, "amplitude A_c of the cross level (m)", unit="m", start=2.0e-3),
    VarSpec("cross_level_wavelength", "Real", _P, "wavelength L_c of the cross level (m)", unit="m", start=25.0,
            min=0.0, min_exclusive=True),
    VarSpec("fade_in_length", "Real", _P, "length L_f over which the irregularity fades in from s_0 (m)",
            unit="m", start=20.0, min=0.0),
    VarSpec("pan_base.dx", "Real", "output", "running displacement of the pantograph base point (m)", unit="m"),
    VarSpec("pan_base.dy", "Real", "output", "lateral displacement of the pantograph base point (m)", unit="m"),
    VarSpec("pan_base.dz", "Real", "output", "vertical displacement of the pantograph base point (m)", unit="m"),
    VarSpec("pan_base.vz", "Real", "output", "vertical velocity of the pantograph base point (m/s)", unit="m/s"),
    VarSpec("pan_base.roll", "Real", "output", "roll of the car body at the pantograph base (rad)", unit="rad"),
    VarSpec("pan_base.pitch", "Real", "output", "pitch of the car body at the pantograph base (rad)", unit="rad"),
    VarSpec("pan_base.yaw", "Real", "output", "yaw of the car body at the pantograph base (rad); 0 here",
            unit="rad"),
    VarSpec("body.z", "Real", "output", "bounce of the car body centre of gravity (m)", unit="m"),
)

DT_S = 1e-3
"""The internal step (s)."""
_BETA, _GAMMA = 0.25, 0.5
# constant factors of the Newmark step, each written as the step's formula groups it (so the same numbers):
# beta dt, beta dt^2, 1/(2 beta) - 1, gamma/(beta dt), gamma/beta - 1, dt (gamma/(2 beta) - 1)
_BDT, _BDT2 = _BETA * DT_S, _BETA * DT_S * DT_S
_A_HALF = 0.5 / _BETA - 1
_G_BDT, _G_B = _GAMMA / (_BETA * DT_S), _GAMMA / _BETA - 1
_DT_G_B = DT_S * (0.5 * _GAMMA / _BETA - 1)

OUTPUTS = tuple(s.name for s in VARIABLES if s.causality == "output")
BLOCK_STEPS = 256


# ------------------------------------------------------------------------------------------------ physics
@dataclass(frozen=True)
class CarBodyParameters:
    """The model's parameters, named as its FMI parameters (SI units, see VARIABLES).

    ``train_speed`` V (m/s), ``pantograph_start_position`` s_p0 (m), ``mass`` m (kg), ``pitch_inertia`` J_y
    and ``roll_inertia`` J_x (kg m^2), ``bogie_half_distance`` a and ``spring_half_spacing`` b (m),
    ``spring_stiffness`` k (N/m) and ``damper_damping`` c (N s/m) of one suspension point, ``pantograph_x``
    x_p and ``roof_height`` h_r (m), ``vertical_amplitude`` A_v and ``vertical_wavelength`` L_v (m),
    ``cross_level_amplitude`` A_c and ``cross_level_wavelength`` L_c (m), ``fade_in_length`` L_f (m).
    """

    train_speed: float
    pantograph_start_position: float
    mass: float
    pitch_inertia: float
    roll_inertia: float
    bogie_half_distance: float
    spring_half_spacing: float
    spring_stiffness: float
    damper_damping: float
    pantograph_x: float
    roof_height: float
    vertical_amplitude: float
    vertical_wavelength: float
    cross_level_amplitude: float
    cross_level_wavelength: float
    fade_in_length: float


@dataclass(frozen=True)
class CarBodySystem:
    """What the parameters give once, for the step: modal matrices, the track's and the geometry's constants.

    Attributes
    ----------
    modal : tuple of (m, c, k), one per coordinate (z, theta, phi)
        Mass, damping and stiffness of the three uncoupled coordinates (kg, N s/m, N/m; kg m^2, N m s, N m
        for the rotations).
    newmark : tuple of (m, c, k_eff)
        The same with the Newmark effective stiffness ``k + gamma/(beta dt) c + m/(beta dt^2)``.
    speed : float
        V (m/s).
    s_body0 : float
        Body centre at t = 0: the pantograph's start minus x_p (m).
    s_fade0 : float
        Front bogie at t = 0, where the fade-in starts (m).
    bogies : (float, float)
        x_i of the bogies (m).
    sides : tuple of (y_i, sign(y_i) / 2)
    k, cv : float
        k (N/m) and c V (N s/m m/s).
    fade_in_m : float
        L_f.
    av, w1, w2, half_w2, ac, wc, ac_wc : float
        A_v, 2 pi / L_v, 2 pi / (0.27 L_v), w2 / 2, A_c, 2 pi / L_c, A_c wc.
    roof_height, pantograph_x : float
        h_r, x_p (m).
    """

    modal: tuple[tuple[float, float, float], ...]
    newmark: tuple[tuple[float, float, float], ...]
    speed: float
    s_body0: float
    s_fade0: float
    bogies: tuple[float, float]
    sides: tuple[tuple[float, float], ...]
    k: float
    cv: float
    fade_in_m: float
    av: float
    w1: float
    w2: float
    half_w2: float
    ac: float
    wc: float
    ac_wc: float
    roof_height: float
    pantograph_x: float


State = tuple[list[float], list[float], list[float]]
"""(q, q', q''): the coordinates (z, theta, phi) in m and rad, their rates and accelerations."""


def car_body_system(p: CarBodyParameters) -> CarBodySystem:
    """The constants of the step from the parameters (the equations of the module docstring)."""
    a, b, k, c = p.bogie_half_distance, p.spring_half_spacing, p.spring_stiffness, p.damper_damping
    modal = ((p.mass, 4 * c, 4 * k), (p.pitch_inertia, 4 * c * a * a, 4 * k * a * a),
             (p.roll_inertia, 4 * c * b * b, 4 * k * b * b))
    lv = p.vertical_wavelength
    w2 = 2 * math.pi / (0.27 * lv)
    wc = 2 * math.pi / p.cross_level_wavelength
    s_body0 = p.pantograph_start_position - p.pantograph_x
    return CarBodySystem(
        modal=modal, newmark=tuple((m, c_j, k_j + _G_BDT * c_j + m / _BDT2) for m, c_j, k_j in modal),
        speed=p.train_speed,
        # s_0: the front bogie at t = 0, so neither bogie feels the track before it has run onto the fade-in
        s_body0=s_body0, s_fade0=s_body0 + a, bogies=(a, -a), sides=((b, 0.5), (-b, -0.5)),
        k=k, cv=c * p.train_speed, fade_in_m=p.fade_in_length, av=p.vertical_amplitude, w1=2 * math.pi / lv,
        w2=w2, half_w2=0.5 * w2, ac=p.cross_level_amplitude, wc=wc, ac_wc=p.cross_level_amplitude * wc,
        roof_height=p.roof_height, pantograph_x=p.pantograph_x)


def track(s: float, co: CarBodySystem) -> tuple[float, float, float, float]:
    """Vertical profile f p, cross level f l at ``s`` (m along the line) and their derivatives along the line
    (m, m/m), the fade-in ``f`` included."""
    u = (s - co.s_fade0) / co.fade_in_m if co.fade_in_m > 0 else 1.0
    if u <= 0.0:
        return 0.0, 0.0, 0.0, 0.0
    f, df = (1.0, 0.0) if u >= 1.0 else (u * u * (3 - 2 * u), 6 * u * (1 - u) / co.fade_in_m)
    w1s, w2s, wcs = co.w1 * s, co.w2 * s + 1.0, co.wc * s
    p = co.av * (math.sin(w1s) + 0.5 * math.sin(w2s))
    dp = co.av * (co.w1 * math.cos(w1s) + co.half_w2 * math.cos(w2s))
    lev, dlev = co.ac * math.sin(wcs), co.ac_wc * math.cos(wcs)
    return f * p, df * p + f * dp, f * lev, df * lev + f * dlev


def suspension_forces(n: int, co: CarBodySystem) -> tuple[float, float, float]:
    """Generalised suspension forces from the track at step ``n`` (t = n dt): (N, N m, N m) on (z, theta, phi),
    ``sum_i (k r_i + c r_i')`` weighted by 1, ``-x_i`` and ``y_i``."""
    s = co.s_body0 + co.speed * (n * DT_S)
    k, cv = co.k, co.cv
    f0 = f1 = f2 = 0.0
    for x_i in co.bogies:
        p, dp, lev, dlev = track(s + x_i, co)
        for y_i, side in co.sides:
            force = k * (p + side * lev) + cv * (dp + side * dlev)
            f0 += force
            f1 -= x_i * force
            f2 += y_i * force
    return f0, f1, f2


def initial_state(co: CarBodySystem) -> State:
    """At rest at t = 0: the static deflection under the track there (none before the fade-in)."""
    f = suspension_forces(0, co)
    q = [fj / kj for fj, (_m, _c, kj) in zip(f, co.modal)]
    qdd = [(fj - kj * qj) / mj for fj, qj, (mj, _c, kj) in zip(f, q, co.modal)]
    return q, [0.0, 0.0, 0.0], qdd


def newmark_step(f, co: CarBodySystem, q0s, v0s, a0s) -> State:
    """One Newmark average-acceleration step of the three coordinates under the forces ``f`` at its end."""
    dt = DT_S
    q, qd, qdd = [], [], []
    for fj, (m, c, k_eff), q0, v0, a0 in zip(f, co.newmark, q0s, v0s, a0s):
        rhs = (fj + m * (q0 / _BDT2 + v0 / _BDT + _A_HALF * a0)
               + c * (_G_BDT * q0 + _G_B * v0 + _DT_G_B * a0))
        q1 = rhs / k_eff
        a1 = (q1 - q0) / _BDT2 - v0 / _BDT - _A_HALF * a0
        q.append(q1)
        qd.append(v0 + dt * ((1 - _GAMMA) * a0 + _GAMMA * a1))
        qdd.append(a1)
    return q, qd, qdd


def states_ahead(co: CarBodySystem, state: State, n: int, count: int) -> list[State]:
    """The states of steps ``n + 1 .. n + count`` from ``state``, that of step ``n``."""
    out = []
    for k in range(n + 1, n + 1 + count):
        state = newmark_step(suspension_forces(k, co), co, *state)
        out.append(state)
    return out


def roof_motion(co: CarBodySystem, state: State) -> list[float]:
    """The outputs, in the order of OUTPUTS: the pantograph base's dx, dy, dz (m), vz (m/s), roll, pitch,
    yaw (rad), and the bounce z of the centre of gravity (m)."""
    q, v = state[0], state[1]
    hr, xp = co.roof_height, co.pantograph_x
    return [hr * q[1], -hr * q[2], q[0] - xp * q[1], v[0] - xp * v[1], q[2], q[1], 0.0, q[0]]


# ------------------------------------------------------------------------------------------------ FMI
_PARAMETERS = tuple(s for s in VARIABLES if s.causality == "parameter")


class CarBody(CatsimSlave):
    """Car body bounce, pitch and roll on its secondary suspension (see module docstring); the physics is in
    the functions above, the states of ``BLOCK_STEPS`` steps computed ahead at a time."""

    author = "catsim"
    description = "mock car body on its secondary suspension, excited by a track irregularity; roof motion out"
    version = "0.1.0"

    DEFAULT_DT_S = DT_S

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._state: State | None = None  # at step self._step
        self._step = 0
        self._system: CarBodySystem | None = None  # from the parameters (see _fixed_system)
        self._block: list[State] = []  # states ahead, from ...
        self._block_start = 0  # ... this step on
        self._roof: list[float] | None = None  # the outputs at the current step, computed when first read
        self.register_specs(VARIABLES, {name: self._output_getter(k) for k, name in enumerate(OUTPUTS)})

    def _parameters(self) -> CarBodyParameters:
        return CarBodyParameters(**{s.name: getattr(self, s.attr) for s in _PARAMETERS})

    # ---------------------------------------------------------------------------------------------- hooks
    def _initialise(self) -> float:
        self._start()
        return DT_S

    def _advance(self, n_target: int) -> None:
        """Advance to internal step ``n_target`` (if ahead), taking the states from the block computed ahead."""
        while self._step < n_target:
            j = self._step + 1 - self._block_start  # where the next step is in the block
            if not 0 <= j < len(self._block):
                assert self._state is not None  # set by _initialise
                self._block = states_ahead(self._fixed_system(), self._state, self._step, BLOCK_STEPS)
                self._block_start, j = self._step + 1, 0
            m = min(n_target - self._step, len(self._block) - j)
            self._state = self._block[j + m - 1]
            self._step += m
        self._roof = None

    def _save(self) -> dict:
        q, qd, qdd = self._state if self._state is not None else (None, None, None)
        return {"step": self._step, "q": q, "qd": qd, "qdd": qdd}

    def _load(self, data: dict) -> None:
        self._step = int(data["step"])
        q, qd, qdd = (None if data[k] is None else [float(x) for x in data[k]] for k in ("q", "qd", "qdd"))
        self._state = None if q is None or qd is None or qdd is None else (q, qd, qdd)
        self._roof = None
        self._block = []
        self._system = None  # the restored parameters may differ

    def _start(self) -> None:
        self._step = 0
        self._roof = None
        self._block = []
        self._system = car_body_system(self._parameters())
        self._state = initial_state(self._system)

    def _fixed_system(self) -> CarBodySystem:
        """The system of the parameters: made by ``_start`` (again at initialisation, when they are fixed)
        or, after a restored state, from the restored parameters."""
        if self._system is None:
            self._system = car_body_system(self._parameters())
        return self._system

    def _output_getter(self, k: int):
        def get() -> float:
            roof = self._roof
            if roof is None:
                if self._state is None:
                    self._start()  # outputs are known in initialisation mode: the body at rest
                state = self._state
                assert state is not None
                roof = self._roof = roof_motion(self._fixed_system(), state)
            return roof[k]
        return get
