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
"""

from __future__ import annotations

from catsim_fmu_requirements import check_host

check_host("TunnelAero", packages=(("numpy", "1.26"),))  # before any third-party import

import math

from catsim_fmi_common import CatsimSlave, VarSpec, balance_pythonfmu_import, release_pythonfmu_at_exit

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


class TunnelAero(CatsimSlave):
    """Pantograph lift with a tunnel (see module docstring)."""

    author = "catsim"
    description = "mock aerodynamics: pantograph lift ~ V^2, higher in a tunnel, with a first-order transient"
    version = "0.1.0"

    DEFAULT_DT_S = DT_S

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._lift = None
        self._step = 0
        self._constants: tuple[float, float] | None = None  # open-air lift and decay per step, from the parameters
        self.register_specs(VARIABLES, {"lift": self._output})
        if self.resources:  # in a host, not at build time
            release_pythonfmu_at_exit()

    # ---------------------------------------------------------------------------------------------- hooks
    def _initialise(self) -> float:
        self._lift = self._open_air()
        self._step = 0
        self._constants = None
        return DT_S

    def _advance(self, n_target: int) -> None:
        if self._constants is None:  # parameters are fixed after initialisation
            self._constants = (self._open_air(), math.exp(-DT_S / self._v_time_constant)
                               if self._v_time_constant > 0 else 0.0)
        open_air, decay = self._constants
        x = self._v_position
        target = open_air * (self._v_tunnel_factor if self._v_tunnel_start <= x < self._v_tunnel_end else 1.0)
        while self._step < n_target:
            self._lift = target + (self._lift - target) * decay
            self._step += 1

    def _save(self) -> dict:
        return {"step": self._step, "lift": self._lift}

    def _load(self, data: dict) -> None:
        self._step = int(data["step"])
        self._lift = None if data["lift"] is None else float(data["lift"])
        self._constants = None

    def _open_air(self) -> float:
        return self._v_lift_coefficient * self._v_train_speed ** 2

    def _output(self) -> float:
        return self._open_air() if self._lift is None else float(self._lift)
