"""TunnelAero: a mock aerodynamics FMU, the lift on the pantograph in open air and in a tunnel.

Equations
---------
The quasi-steady lift rises with the square of the train speed ``V`` and is ``k_t`` times higher between the
tunnel portals ``x_1 <= x < x_2`` (``x``: the pantograph position, an input)::

    L*(x) = c_L V^2 (k_t if x_1 <= x < x_2 else 1)
    tau dL/dt = L*(x) - L                      first-order transient at the portals

integrated exactly over each internal step ``dt`` with ``x`` held at its value at the start of the
communication step: ``L_{n+1} = L* + (L_n - L*) exp(-dt / tau)``. The train starts in open air in steady flow,
``L(t0) = c_L V^2`` (the tunnel must not contain the start position). The numbers are plausible, not measured.

The physics is in plain functions of :class:`TunnelAeroParameters` (:func:`open_air_lift`,
:func:`steady_lift`, :func:`decay_per_step`, :func:`advance_lift`); the slave :class:`TunnelAero` copies the
parameters and the position in and the lift out, and the FMI machinery is catsim_fmi_common's.
tests/test_cosim_example_physics.py checks the law and the transient against the closed form.
"""

from __future__ import annotations

from catsim_pythonfmu_defects import balance_pythonfmu_import, release_pythonfmu_at_exit

release_pythonfmu_at_exit()  # first: an instantiation the host check refuses leaves pythonfmu's state too;
# pythonfmu runs this source again at every fmi2Instantiate, so it is registered (last) each time

from catsim_fmu_requirements import check_host

check_host("TunnelAero", packages=(("numpy", "1.26"),))  # before any third-party import

import math
from dataclasses import dataclass

from catsim_fmi_common import CatsimSlave, VarSpec

balance_pythonfmu_import(globals(), locals())

VARIABLES: tuple[VarSpec, ...] = (
    VarSpec("train_speed", "Real", "parameter", "train speed V (m/s)", unit="m/s", start=300.0 / 3.6, min=0.0),
    VarSpec("lift_coefficient", "Real", "parameter", "open-air lift per speed squared c_L (N s^2/m^2)",
            unit="N.s2/m2", start=2.5e-3),
    VarSpec("tunnel_start", "Real", "parameter", "position of the tunnel entrance portal x_1 (m)", unit="m",
            start=300.0),
    VarSpec("tunnel_end", "Real", "parameter", "position of the tunnel exit portal x_2 (m)", unit="m",
            start=450.0),
    VarSpec("tunnel_factor", "Real", "parameter", "lift in the tunnel over lift in open air k_t (1)", unit="1",
            start=1.5, min=0.0),
    VarSpec("time_constant", "Real", "parameter", "time constant tau of the lift transient (s)", unit="s",
            start=0.15, min=0.0),
    VarSpec("position", "Real", "input", "position of the pantograph along the line (m)", unit="m", start=0.0),
    VarSpec("lift", "Real", "output", "aerodynamic lift on the pantograph (N)", unit="N"),
)

DT_S = 1e-3
"""The internal step (s)."""


# ------------------------------------------------------------------------------------------------ physics
@dataclass(frozen=True)
class TunnelAeroParameters:
    """The model's parameters, named as its FMI parameters (SI units, see VARIABLES).

    ``train_speed`` V (m/s), ``lift_coefficient`` c_L (N s^2/m^2), ``tunnel_start`` x_1 and ``tunnel_end`` x_2
    (m), ``tunnel_factor`` k_t (1), ``time_constant`` tau (s).
    """

    train_speed: float
    lift_coefficient: float
    tunnel_start: float
    tunnel_end: float
    tunnel_factor: float
    time_constant: float


def open_air_lift(p: TunnelAeroParameters) -> float:
    """``c_L V^2`` (N): the steady lift in open air, also the lift at ``t0``."""
    return p.lift_coefficient * p.train_speed ** 2


def steady_lift(p: TunnelAeroParameters, position_m: float) -> float:
    """``L*(x)`` (N): the open-air lift, ``k_t`` times higher for ``x_1 <= x < x_2``."""
    return open_air_lift(p) * (p.tunnel_factor if p.tunnel_start <= position_m < p.tunnel_end else 1.0)


def decay_per_step(p: TunnelAeroParameters, dt_s: float = DT_S) -> float:
    """``exp(-dt / tau)``: what is left of ``L - L*`` after one step (0 for tau = 0: ``L`` is ``L*`` at once)."""
    return math.exp(-dt_s / p.time_constant) if p.time_constant > 0 else 0.0


def advance_lift(lift_N: float, target_N: float, decay: float, n_steps: int) -> float:
    """The lift (N) after ``n_steps`` steps towards ``target_N`` held: ``L <- L* + (L - L*) decay`` each step,
    the exact solution of ``tau dL/dt = L* - L`` over a step."""
    for _ in range(n_steps):
        lift_N = target_N + (lift_N - target_N) * decay
    return lift_N


# ------------------------------------------------------------------------------------------------ FMI
_PARAMETERS = tuple(s for s in VARIABLES if s.causality == "parameter")


class TunnelAero(CatsimSlave):
    """Pantograph lift with a tunnel (see module docstring); the physics is in the functions above."""

    author = "catsim"
    description = "mock aerodynamics: pantograph lift ~ V^2, higher in a tunnel, with a first-order transient"
    version = "0.1.0"

    DEFAULT_DT_S = DT_S

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._lift: float | None = None
        self._step = 0
        # the parameters and the decay per step, taken when first stepped (parameters are fixed after initialisation)
        self._fixed: tuple[TunnelAeroParameters, float] | None = None
        self.register_specs(VARIABLES, {"lift": self._output})

    def _parameters(self) -> TunnelAeroParameters:
        return TunnelAeroParameters(**{s.name: getattr(self, s.attr) for s in _PARAMETERS})

    # ---------------------------------------------------------------------------------------------- hooks
    def _initialise(self) -> float:
        self._lift = open_air_lift(self._parameters())
        self._step = 0
        self._fixed = None
        return DT_S

    def _advance(self, n_target: int) -> None:
        if self._fixed is None:
            p = self._parameters()
            self._fixed = (p, decay_per_step(p))
        p, decay = self._fixed
        if n_target > self._step and self._lift is not None:  # the lift is set by _initialise
            self._lift = advance_lift(self._lift, steady_lift(p, self._v_position), decay, n_target - self._step)
            self._step = n_target

    def _save(self) -> dict:
        return {"step": self._step, "lift": self._lift}

    def _load(self, data: dict) -> None:
        self._step = int(data["step"])
        self._lift = None if data["lift"] is None else float(data["lift"])
        self._fixed = None

    def _output(self) -> float:
        return open_air_lift(self._parameters()) if self._lift is None else float(self._lift)
