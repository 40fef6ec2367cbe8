"""The EN 50318:2002 validation: the reference case at 250 and 300 km/h against the acceptance ranges.

:func:`validate_en50318` runs the bundled scenario ``en50318_2002`` once per speed and compares the
statistics of the leading pantograph with :data:`EN50318_2002_RANGES`. It returns plain data (JSON-ready)
and prints nothing; the ``catsim validate en50318`` command formats it.

A quantity passes when ``min <= value <= max`` exactly, without rounding; a value that is not finite fails.
The physical inputs of the scenario are never adjusted here: only the speed and the solver mode change
between cases (the inputs are a reconstruction: see the provenance comment on each value of the scenario).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any, Literal

from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.simulation import simulate

__all__ = ["EN50318_2002_RANGES", "STANDARD", "ValidationProgress", "validate_en50318"]

STANDARD = "EN 50318:2002"

#: Acceptance ranges ``(min, max)`` per speed in km/h and quantity, in the unit of the quantity's name.
#: Source: the acceptance ranges of the EN 50318:2002 reference model, tagged [C] (confirmed in a primary
#: or near-primary source).
#: Read-only: a gate must not be loosened at run time.
EN50318_2002_RANGES: Mapping[float, Mapping[str, tuple[float, float]]] = MappingProxyType({
    250.0: MappingProxyType({
        "mean_N": (110.0, 120.0),
        "std_N": (26.0, 31.0),
        "stat_max_N": (190.0, 210.0),
        "stat_min_N": (20.0, 40.0),
        "max_N": (175.0, 210.0),
        "min_N": (50.0, 75.0),
        "max_uplift_at_support_mm": (48.0, 55.0),
        "contact_loss_percent": (0.0, 0.0),
    }),
    300.0: MappingProxyType({
        "mean_N": (110.0, 120.0),
        "std_N": (32.0, 40.0),
        "stat_max_N": (210.0, 230.0),
        "stat_min_N": (-5.0, 20.0),
        "max_N": (190.0, 225.0),
        "min_N": (30.0, 55.0),
        "max_uplift_at_support_mm": (55.0, 65.0),
        "contact_loss_percent": (0.0, 0.0),
    }),
})

#: Progress of a validation run: ``progress(case_label, step, n_steps)``, e.g. ``("250 km/h", 400, 6480)``.
ValidationProgress = Callable[[str, int, int], None]


def _in_range(value: float, low: float, high: float) -> bool:
    return math.isfinite(value) and low <= value <= high


def validate_en50318(
    mode: Literal["linearized", "nonlinear"] = "linearized",
    progress: ValidationProgress | None = None,
) -> dict[str, Any]:
    """Run the EN 50318:2002 reference case at each speed of :data:`EN50318_2002_RANGES` and check it.

    Parameters
    ----------
    mode : {"linearized", "nonlinear"}
        ``solver.mode`` of the runs.
    progress : callable(case_label, step, n_steps), optional
        Called during each run (about 200 times per case).

    Returns
    -------
    dict
        ``{"standard", "pass", "cases": [...]}``; each case holds ``speed_km_h``, ``static_uplift_N``,
        ``mode``, ``n_dof``, ``element_length_m``, ``dt_s``, ``pass`` and ``quantities``, a dict from
        quantity name (``mean_N``, ..., ``contact_loss_percent``) to ``{"value", "min", "max", "pass"}``.
        The statistics are those of the leading pantograph over the scenario's evaluation window.

    Raises
    ------
    ParameterError
        If ``mode`` is not a solver mode.
    ContactSearchError
        If the pantograph leaves the contact wire.
    """
    path = bundled_scenario("en50318_2002")
    cases = []
    for speed_km_h, ranges in EN50318_2002_RANGES.items():
        scenario = load_scenario(path, overrides=[f"operation.speed_km_h={speed_km_h!r}", f"solver.mode={mode}"])
        label = f"{speed_km_h:g} km/h"

        def report(step: int, n_steps: int, label: str = label) -> None:
            if progress is not None:
                progress(label, step, n_steps)

        result = simulate(scenario, progress=report)
        stats = result.statistics[0]
        values = {**stats.contact_force.as_dict(), "max_uplift_at_support_mm": stats.max_uplift_at_support_mm}
        quantities = {}
        for name, (low, high) in ranges.items():
            value = float(values[name])
            quantities[name] = {"value": value, "min": low, "max": high, "pass": _in_range(value, low, high)}
        cases.append({
            "speed_km_h": speed_km_h,
            "static_uplift_N": scenario.pantographs[0].static_uplift_N,
            "mode": scenario.solver.mode,
            "n_dof": result.n_dof,
            "element_length_m": scenario.solver.element_length_m,
            "dt_s": scenario.solver.time_step_s,
            "pass": all(q["pass"] for q in quantities.values()),
            "quantities": quantities,
        })
    return {"standard": STANDARD, "pass": all(c["pass"] for c in cases), "cases": cases}
