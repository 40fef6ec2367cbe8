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
"""

from __future__ import annotations

from catsim_fmu_requirements import check_host

check_host("CarBody", packages=(("numpy", "1.26"),))  # before any third-party import

import math
from dataclasses import dataclass

from catsim_fmi_common import CatsimSlave, VarSpec, balance_pythonfmu_import, release_pythonfmu_at_exit

balance_pythonfmu_import(globals(), locals())

_P = "parameter"
VARIABLES: tuple[VarSpec, ...] = (
    VarSpec("train_speed", "Real", _P, "train speed V (m/s)", unit="m/s", start=300.0 / 3.6, min=0.0),
    VarSpec("pantograph_start_position", "Real", _P, "position of the pantograph along the line at t = 0 (m)",
            unit="m", start=30.0),
    VarSpec("mass", "Real", _P, "car body mass m (kg)", unit="kg", start=40000.0, min=0.0),
    VarSpec("pitch_inertia", "Real", _P, "car body pitch inertia J_y (kg m^2)", unit="kg.m2", start=2.0e6, min=0.0),
    VarSpec("roll_inertia", "Real", _P, "car body roll inertia J_x (kg m^2)", unit="kg.m2", start=1.0e5, min=0.0),
    VarSpec("bogie_half_distance", "Real", _P, "half distance a between the bogie centres (m)", unit="m",
            start=8.75, min=0.0),
    VarSpec("spring_half_spacing", "Real", _P, "half lateral spacing b of the secondary springs (m)", unit="m",
            start=1.0, min=0.0),
    VarSpec("spring_stiffness", "Real", _P, "vertical stiffness k of one secondary spring (N/m)", unit="N/m",
            start=3.0e5, min=0.0),
    VarSpec("damper_damping", "Real", _P, "vertical damping c of one secondary damper (N s/m)", unit="N.s/m",
            start=2.0e4, min=0.0),
    VarSpec("pantograph_x", "Real", _P, "pantograph base ahead of the centre of gravity x_p (m)", unit="m",
            start=6.0),
    VarSpec("roof_height", "Real", _P, "pantograph base above the centre of gravity h_r (m)", unit="m",
            start=2.0),
    VarSpec("vertical_amplitude", "Real", _P, "amplitude A_v of the vertical track profile (m)", unit="m",
            start=3.0e-3),
    VarSpec("vertical_wavelength", "Real", _P, "main wavelength L_v of the vertical track profile (m)",
            unit="m", start=40.0, min=0.0),
    VarSpec("cross_level_amplitude", "Real", _P, "amplitude A_c of the cross level (m)", unit="m", start=2.0e-3),
    VarSpec("cross_level_wavelength", "Real", _P, "wavelength L_c of the cross level (m)", unit="m", start=25.0,
            min=0.0),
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
_BETA, _GAMMA = 0.25, 0.5
# constant factors of the Newmark step, each written as the step's formula groups it (so the same numbers):
# beta dt, beta dt^2, 1/(2 beta) - 1, gamma/(beta dt), gamma/beta - 1, dt (gamma/(2 beta) - 1)
_BDT, _BDT2 = _BETA * DT_S, _BETA * DT_S * DT_S
_A_HALF = 0.5 / _BETA - 1
_G_BDT, _G_B = _GAMMA / (_BETA * DT_S), _GAMMA / _BETA - 1
_DT_G_B = DT_S * (0.5 * _GAMMA / _BETA - 1)

OUTPUTS = tuple(s.name for s in VARIABLES if s.causality == "output")
BLOCK_STEPS = 256


@dataclass(frozen=True)
class _Constants:
    """What the fixed parameters give once: modal (m, c, k_eff) per coordinate and the track's constants
    (``av``, ``ac``: A_v, A_c; ``w1``, ``w2``, ``wc``: 2 pi / L_v, 2 pi / (0.27 L_v), 2 pi / L_c)."""

    modal: tuple[tuple[float, float, float], ...]
    s_body0: float  # body centre at t = 0: pantograph start minus x_p (m)
    s_fade0: float  # front bogie at t = 0, start of the fade-in (m)
    bogies: tuple[float, float]  # x_i (m)
    sides: tuple[tuple[float, float], ...]  # (y_i, sign(y_i) / 2)
    k: float
    cv: float  # c V (N s/m m/s)
    fade_in_m: float
    av: float
    w1: float
    w2: float
    half_w2: float
    ac: float
    wc: float
    ac_wc: float


class CarBody(CatsimSlave):
    """Car body bounce, pitch and roll on its secondary suspension (see module docstring)."""

    author = "catsim"
    description = "mock car body on its secondary suspension, excited by a track irregularity; roof motion out"
    version = "0.1.0"

    DEFAULT_DT_S = DT_S

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._q = self._qd = self._qdd = None
        self._step = 0
        self._constants: _Constants | None = None  # from the parameters, fixed after initialisation
        self._block: list[tuple[list[float], list[float], list[float]]] = []  # (q, qd, qdd) ahead, from ...
        self._block_start = 0  # ... this step on
        self._roof: list[float] | None = None  # the outputs at the current step, computed when first read
        self.register_specs(VARIABLES, {name: self._output_getter(k) for k, name in enumerate(OUTPUTS)})
        if self.resources:  # in a host, not at build time
            release_pythonfmu_at_exit()

    # ---------------------------------------------------------------------------------------------- hooks
    def _initialise(self) -> float:
        self._start()
        return DT_S

    def _advance(self, n_target: int) -> None:
        self._advance_to(n_target)
        self._roof = None

    def _save(self) -> dict:
        return {"step": self._step, "q": self._q, "qd": self._qd, "qdd": self._qdd}

    def _load(self, data: dict) -> None:
        self._step = int(data["step"])
        self._q, self._qd, self._qdd = (None if data[k] is None else [float(x) for x in data[k]]
                                        for k in ("q", "qd", "qdd"))
        self._roof = None
        self._block = []

    # ---------------------------------------------------------------------------------------------- physics
    def _modal(self) -> tuple[tuple[float, float, float], ...]:
        """Mass, damping and stiffness of the three uncoupled coordinates (z, theta, phi)."""
        a, b, k, c = (self._v_bogie_half_distance, self._v_spring_half_spacing, self._v_spring_stiffness,
                      self._v_damper_damping)
        return ((self._v_mass, 4 * c, 4 * k), (self._v_pitch_inertia, 4 * c * a * a, 4 * k * a * a),
                (self._v_roll_inertia, 4 * c * b * b, 4 * k * b * b))

    def _make_constants(self) -> _Constants:
        a, b = self._v_bogie_half_distance, self._v_spring_half_spacing
        lv = self._v_vertical_wavelength
        w2 = 2 * math.pi / (0.27 * lv)
        wc = 2 * math.pi / self._v_cross_level_wavelength
        s_body0 = self._v_pantograph_start_position - self._v_pantograph_x
        return _Constants(
            modal=tuple((m, c, k + _G_BDT * c + m / _BDT2) for m, c, k in self._modal()),
            # s_0: the front bogie at t = 0, so neither bogie feels the track before it has run onto the fade-in
            s_body0=s_body0, s_fade0=s_body0 + a, bogies=(a, -a), sides=((b, 0.5), (-b, -0.5)),
            k=self._v_spring_stiffness, cv=self._v_damper_damping * self._v_train_speed,
            fade_in_m=self._v_fade_in_length, av=self._v_vertical_amplitude, w1=2 * math.pi / lv, w2=w2,
            half_w2=0.5 * w2, ac=self._v_cross_level_amplitude, wc=wc, ac_wc=self._v_cross_level_amplitude * wc)

    @staticmethod
    def _track(s: float, co: _Constants) -> tuple[float, float, float, float]:
        """Vertical profile p, cross level l at ``s`` and their derivatives along the line (m, m/m)."""
        u = (s - co.s_fade0) / co.fade_in_m if co.fade_in_m > 0 else 1.0
        if u <= 0.0:
            return 0.0, 0.0, 0.0, 0.0
        f, df = (1.0, 0.0) if u >= 1.0 else (u * u * (3 - 2 * u), 6 * u * (1 - u) / co.fade_in_m)
        w1s, w2s, wcs = co.w1 * s, co.w2 * s + 1.0, co.wc * s
        p = co.av * (math.sin(w1s) + 0.5 * math.sin(w2s))
        dp = co.av * (co.w1 * math.cos(w1s) + co.half_w2 * math.cos(w2s))
        lev, dlev = co.ac * math.sin(wcs), co.ac_wc * math.cos(wcs)
        return f * p, df * p + f * dp, f * lev, df * lev + f * dlev

    def _force(self, n: int, co: _Constants) -> tuple[float, float, float]:
        """Generalised suspension forces from the track at step ``n``: (N, N m, N m)."""
        s = co.s_body0 + self._v_train_speed * (n * DT_S)
        k, cv = co.k, co.cv
        f0 = f1 = f2 = 0.0
        for x_i in co.bogies:
            p, dp, lev, dlev = self._track(s + x_i, co)
            for y_i, side in co.sides:
                force = k * (p + side * lev) + cv * (dp + side * dlev)
                f0 += force
                f1 -= x_i * force
                f2 += y_i * force
        return f0, f1, f2

    def _start(self) -> None:
        self._step = 0
        self._constants = None
        self._roof = None
        self._block = []
        co = self._make_constants()
        f = self._force(0, co)
        self._q = [fj / kj for fj, (_m, _c, kj) in zip(f, self._modal())]
        self._qd = [0.0, 0.0, 0.0]
        self._qdd = [(fj - kj * qj) / mj for fj, qj, (mj, _c, kj) in zip(f, self._q, self._modal())]

    def _advance_to(self, n_target: int) -> None:
        """Advance to internal step ``n_target`` (if ahead), taking the states from the block computed ahead."""
        while self._step < n_target:
            j = self._step + 1 - self._block_start  # where the next step is in the block
            if not 0 <= j < len(self._block):
                self._compute_block()
                j = 0
            m = min(n_target - self._step, len(self._block) - j)
            self._q, self._qd, self._qdd = self._block[j + m - 1]
            self._step += m

    def _compute_block(self) -> None:
        """The next BLOCK_STEPS states from the current one."""
        co = self._constants
        if co is None:  # parameters are fixed after initialisation
            co = self._constants = self._make_constants()
        state, n = (self._q, self._qd, self._qdd), self._step
        block = []
        for k in range(n + 1, n + 1 + BLOCK_STEPS):
            state = self._newmark(self._force(k, co), co, *state)
            block.append(state)
        self._block, self._block_start = block, n + 1

    @staticmethod
    def _newmark(f, co: _Constants, q0s, v0s, a0s) -> tuple[list[float], list[float], list[float]]:
        """One Newmark average-acceleration step of the three coordinates under the forces ``f`` at its end."""
        dt = DT_S
        q, qd, qdd = [], [], []
        for fj, (m, c, k_eff), q0, v0, a0 in zip(f, co.modal, q0s, v0s, a0s):
            rhs = (fj + m * (q0 / _BDT2 + v0 / _BDT + _A_HALF * a0)
                   + c * (_G_BDT * q0 + _G_B * v0 + _DT_G_B * a0))
            q1 = rhs / k_eff
            a1 = (q1 - q0) / _BDT2 - v0 / _BDT - _A_HALF * a0
            q.append(q1)
            qd.append(v0 + dt * ((1 - _GAMMA) * a0 + _GAMMA * a1))
            qdd.append(a1)
        return q, qd, qdd

    def _roof_motion(self) -> list[float]:
        """The outputs, in the order of OUTPUTS, at the current step."""
        if self._q is None:
            self._start()  # outputs are known in initialisation mode: the body at rest
        q, v = self._q, self._qd
        hr, xp = self._v_roof_height, self._v_pantograph_x
        return [hr * q[1], -hr * q[2], q[0] - xp * q[1], v[0] - xp * v[1], q[2], q[1], 0.0, q[0]]

    def _output_getter(self, k: int):
        def get() -> float:
            roof = self._roof
            if roof is None:
                roof = self._roof = self._roof_motion()
            return roof[k]
        return get
