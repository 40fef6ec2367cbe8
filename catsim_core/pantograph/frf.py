"""Frequency response of a linear pantograph at its head: receptance and apparent mass.

For any :class:`~catsim_core.pantograph.model.PantographModel` (lumped chain or 3D frame), a harmonic
upward force ``F e^{i w t}`` at the head reference point (generalised force ``h F``, ``h = head_load``)
gives the head's vertical displacement ``X e^{i w t}`` with the *receptance*::

    H(w) = X / F = h^T (K - w^2 M + i w C)^{-1} h        (m/N)

The *apparent mass* is the force per head acceleration, ``F / (-w^2 X)``::

    m_app(w) = -1 / (w^2 H(w))                             (kg, complex)

For one mass ``m`` on a spring ``k`` and damper ``c``, ``m_app = m - k / w^2 - i c / w``: below the
pantograph's resonances the stiffness term dominates. :func:`dynamic_mass_kg` removes it,
``Re(1/H(0) - 1/H(w)) / w^2``, which tends at low frequency to ``x^T M x`` with ``x = K^{-1} h / H(0)``:
the mass of the static deflection shape (for a pantograph with a soft drive, its rigid raising mode)
normalised to a unit head displacement.

:func:`compare_with_en50318` writes a CSV (and a plot if matplotlib is installed) of the bundled 3D
models against the EN 50318:2002 two-mass model (as reconstructed from one public code repository, [S]).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from catsim_core.pantograph.model import PantographModel

__all__ = ["apparent_mass_kg", "compare_with_en50318", "dynamic_mass_kg", "en50318_two_mass", "receptance",
           "two_mass_receptance"]


def receptance(model: PantographModel, frequencies_Hz: np.ndarray | float) -> np.ndarray:
    """Head receptance ``H(w)`` (m/N, complex) at each frequency, shape of `frequencies_Hz`."""
    f = np.asarray(frequencies_Hz, float)
    h = model.head_load
    out = np.empty(f.size, complex)
    for i, w in enumerate(2.0 * np.pi * f.ravel()):
        dynamic = model.stiffness - w**2 * model.mass_kg + 1j * w * model.damping
        out[i] = h @ np.linalg.solve(dynamic, h)
    return out.reshape(f.shape)


def apparent_mass_kg(model: PantographModel, frequencies_Hz: np.ndarray | float) -> np.ndarray:
    """Apparent mass ``-1 / (w^2 H(w))`` (kg, complex) at each frequency (> 0 Hz)."""
    f = np.asarray(frequencies_Hz, float)
    w = 2.0 * np.pi * f
    return -1.0 / (w**2 * receptance(model, f))


def dynamic_mass_kg(model: PantographModel, frequencies_Hz: np.ndarray | float) -> np.ndarray:
    """Mass part of the head's dynamic stiffness, ``Re(1/H(0) - 1/H(w)) / w^2`` (kg), frequencies > 0 Hz.

    ``1/H(0)`` is the static head stiffness; it is 0 when K is singular (a free mechanism).
    """
    f = np.asarray(frequencies_Hz, float)
    w = 2.0 * np.pi * f
    try:
        static = 1.0 / float(model.head_load @ np.linalg.solve(model.stiffness, model.head_load))
    except np.linalg.LinAlgError:
        static = 0.0
    return np.real(static - 1.0 / receptance(model, f)) / w**2


def two_mass_receptance(m1_kg: float, m2_kg: float, k1_N_m: float, k2_N_m: float, c1_Ns_m: float,
                        c2_Ns_m: float, frequencies_Hz: np.ndarray | float) -> np.ndarray:
    """Closed-form head receptance of the two-mass chain (head m1 on k1, c1; frame m2 on k2, c2 to the roof).

    With ``z_i = k_i + i w c_i`` and ``d_i = -w^2 m_i`` the dynamic stiffness is
    ``[[d1 + z1, -z1], [-z1, d2 + z1 + z2]]`` and its inverse's head entry is
    ``H = (d2 + z1 + z2) / ((d1 + z1)(d2 + z1 + z2) - z1^2)`` (m/N, complex).
    """
    w = 2.0 * np.pi * np.asarray(frequencies_Hz, float)
    z1, z2 = k1_N_m + 1j * w * c1_Ns_m, k2_N_m + 1j * w * c2_Ns_m
    d1, d2 = -(w**2) * m1_kg, -(w**2) * m2_kg
    return (d2 + z1 + z2) / ((d1 + z1) * (d2 + z1 + z2) - z1**2)


def en50318_two_mass(static_uplift_N: float = 120.0) -> PantographModel:
    """The EN 50318:2002 two-mass pantograph (as reconstructed from one public code repository, [S]) as a lumped :class:`PantographModel`."""
    from catsim_core.pantograph.lumped import build_pantograph
    from catsim_core.scenario import PantographParams

    return build_pantograph(PantographParams(
        name="EN 50318 two-mass", masses_kg=(7.2, 15.0), stiffnesses_N_m=(4200.0, 50.0), dampings_Ns_m=(10.0, 90.0),
        static_uplift_N=static_uplift_N, provenance="EN 50318:2002 reference pantograph [S]"))


def compare_with_en50318(out_dir: str | Path, frequencies_Hz: np.ndarray | None = None,
                         models: Mapping[str, PantographModel] | None = None, plot: bool = True,
                         ) -> dict[str, dict[str, np.ndarray]]:
    """Receptance and apparent mass of the bundled 3D models and the EN 50318 two-mass model.

    Parameters
    ----------
    out_dir : path
        Receives ``pantograph_frf.csv`` (one row per frequency: for each model ``|H|`` in m/N, the phase
        in degrees, ``|m_app|`` and the dynamic mass in kg) and, when `plot` and matplotlib is installed,
        ``pantograph_frf.png``.
    frequencies_Hz : ndarray, optional
        Default 0.1-30 Hz, 300 points log-spaced.
    models : mapping, optional
        Name -> model; default the two bundled 3D sets at 120 N and the EN 50318 model.

    Returns
    -------
    dict
        Per model: ``{"frequency_Hz", "receptance_m_N", "apparent_mass_kg", "dynamic_mass_kg"}`` arrays.
    """
    from catsim_core.pantograph.frame3d import build_frame3d, bundled_frame3d, load_frame3d

    f = np.geomspace(0.1, 30.0, 300) if frequencies_Hz is None else np.asarray(frequencies_Hz, float)
    if models is None:
        models = {name: build_frame3d(load_frame3d(bundled_frame3d(name)), static_uplift_N=120.0)
                  for name in ("single_arm_conventional", "shinkansen")}
        models = {**models, "en50318_two_mass": en50318_two_mass()}
    results = {name: {"frequency_Hz": f, "receptance_m_N": receptance(m, f), "apparent_mass_kg": apparent_mass_kg(m, f),
                      "dynamic_mass_kg": dynamic_mass_kg(m, f)} for name, m in models.items()}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "pantograph_frf.csv").open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["frequency_Hz"] + [f"{name}.{q}" for name in results
                                            for q in ("abs_H_m_N", "phase_H_deg", "abs_apparent_mass_kg",
                                                      "dynamic_mass_kg")])
        for i, fi in enumerate(f):
            row = [f"{fi:.6g}"]
            for r in results.values():
                h = r["receptance_m_N"][i]
                row += [f"{abs(h):.6e}", f"{np.degrees(np.angle(h)):.3f}", f"{abs(r['apparent_mass_kg'][i]):.6g}",
                        f"{r['dynamic_mass_kg'][i]:.6g}"]
            writer.writerow(row)
    if plot:
        try:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            return results
        fig, (ax_h, ax_m) = plt.subplots(2, 1, figsize=(7, 7), sharex=True)
        for name, r in results.items():
            ax_h.loglog(f, np.abs(r["receptance_m_N"]), label=name)
            ax_m.loglog(f, np.abs(r["apparent_mass_kg"]), label=name)
        ax_h.set_ylabel("|H| head receptance (m/N)")
        ax_m.set_ylabel("|apparent mass| (kg)")
        ax_m.set_xlabel("frequency (Hz)")
        ax_h.legend()
        for ax in (ax_h, ax_m):
            ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / "pantograph_frf.png", dpi=120)
        plt.close(fig)
    return results


if __name__ == "__main__":
    import sys

    compare_with_en50318(sys.argv[1] if len(sys.argv) > 1 else ".")
