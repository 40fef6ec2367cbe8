"""What ``summary.json`` holds: the record of one run that ``catsim run`` and a study's cases write."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from catsim_core import __version__
from catsim_core.params import to_dict
from catsim_core.scenario import Scenario
from catsim_core.simulation import SimulationResult
from catsim_core.solver.kernels import resolve_kernels

__all__ = ["design_deviation_m", "run_summary"]


def run_summary(scenario_file: Path, overrides: list[str], scenario: Scenario,
                result: SimulationResult, warnings_shown: Sequence[Mapping[str, str]] = ()) -> dict[str, Any]:
    """The content of ``summary.json``: inputs echoed, warnings, statistics, contacts, run figures, static state.

    ``catsim run`` writes it beside the time series; a parameter study writes it for every case.
    """
    profile = result.static_profile
    height = np.asarray(profile["contact_wire_height_m"])
    return {
        "catsim_version": __version__,
        "scenario_file": str(scenario_file.resolve()),
        "overrides": overrides,
        "inputs": to_dict(scenario),
        "warnings": list(warnings_shown),
        "statistics": [s.as_dict() for s in result.statistics],
        "contacts": result.contacts,
        "run": {
            **run_figures(scenario, result),
            "counters": result.counters,
        },
        "static": {
            "dropper_x_m": np.asarray(profile["dropper_x_m"]).tolist(),
            "dropper_length_m": np.asarray(profile["dropper_length_m"]).tolist(),
            "dropper_static_force_N": np.asarray(profile["dropper_static_force_N"]).tolist(),
            "contact_wire_height_min_m": float(height.min()),
            "contact_wire_height_max_m": float(height.max()),
            "contact_wire_height_deviation_from_design_max_m": design_deviation_m(profile),
            "elasticity_x_m": np.asarray(profile["elasticity_x_m"]).tolist(),
            "elasticity_mm_N": np.asarray(profile["elasticity_mm_N"]).tolist(),
            # every OCL (index k is line_index k of static_profile.csv and elasticity.csv)
            "lines": [{"line_index": k, "name": ln["name"],
                       "contact_wire_height_min_m": float(np.min(ln["contact_wire_height_m"])),
                       "contact_wire_height_max_m": float(np.max(ln["contact_wire_height_m"])),
                       "contact_wire_height_deviation_from_design_max_m": design_deviation_m(ln),
                       "elasticity_x_m": np.asarray(ln["elasticity_x_m"]).tolist(),
                       "elasticity_mm_N": np.asarray(ln["elasticity_mm_N"]).tolist()}
                      for k, ln in enumerate(profile["lines"])],
            **(result.static_state.summary() if result.static_state is not None else {}),
        },
        "wave_speed_km_h": scenario.wave_speed_m_s * 3.6,
        "speed_ratio": scenario.speed_ratio,
    }


def run_figures(scenario: Scenario, result: SimulationResult) -> dict[str, Any]:
    """What a run was and cost: mode, kernels, DOFs, step, steps, simulated, set-up and wall time, real-time factor.

    ``summary.json``'s ``run`` and ``catsim bench`` both report these.
    """
    simulated_s = result.steps * scenario.solver.time_step_s
    return {"mode": scenario.solver.mode, "kernels": resolve_kernels(scenario.solver.kernels),
            "n_dof": result.n_dof, "dt_s": scenario.solver.time_step_s, "steps": result.steps,
            "simulated_time_s": simulated_s, "setup_time_s": result.setup_time_s,
            "wall_time_s": result.wall_time_s, "real_time_factor": result.wall_time_s / simulated_s}


def design_deviation_m(profile: Mapping[str, np.ndarray]) -> float:
    """Largest ``|static - design|`` contact wire height over the stations (m)."""
    return float(np.max(np.abs(np.asarray(profile["contact_wire_height_m"])
                               - np.asarray(profile["design_contact_wire_height_m"]))))
