"""Make ``en50318_measured.csv``: the EN 50318 line with four defects, as a recording car would measure it.

Usage::

    python catsim_core/scenarios/make_en50318_measured.py [--seed 50318] [--only DEFECT ...] [--out FILE]

The line is the EN 50318:2002 reference catenary (``en50318_2002.toml``), laid out and form-found as designed,
then changed as a line in service is, and solved for its static state (:func:`as_built`):

- ``dropper_short``: the dropper at 270.0 m (span 4, the fifth) is 30 mm short (its rest length less 30 mm);
- ``heavy_clamp``: a 2.5 kg clamp on the contact wire at 333.25 m, between the droppers at 330 and 336.5 m,
  fitted after the line was regulated (its weight was not in the form-finding). ``en50318_measured.toml``
  declares it (``[[line.contact_wire_masses]]``): a recording car sees its sag, not its mass;
- ``support_high``: the cantilever of support 7 (420 m) mounted 20 mm high (the anchors of its messenger
  support and of its steady arm 20 mm up, the droppers as designed), a 20 mm height step at that support;
- ``stagger_noise``: 10 mm rms of normal noise on the measured stagger.

The static contact wire and messenger are sampled as a recording car samples them: spacings drawn from
0.05 to 3 m (log-uniform), two gaps (150.0-153.5 m, over the dropper at 150 m, which the data then cannot
determine; 505-508 m, between droppers), normal noise of 2 mm rms on the contact wire height and 3 mm rms on
the messenger height. The random numbers come from ``numpy.random.default_rng(seed)``: the same seed gives
the same file. ``--only`` keeps the named defects only, none when it names none (the README's runs of one
defect at a time, and their baseline).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np

from catsim_core.alignment import Alignment, straight_track
from catsim_core.fem.model import DOF_PER_NODE, beam_operators
from catsim_core.ocl.layout import DROPPER, build_line, spring_index, stations
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.solver.statics import static_equilibrium

HERE = Path(__file__).resolve().parent
DEFECTS = ("dropper_short", "heavy_clamp", "support_high", "stagger_noise")
SHORT_DROPPER_X_M, SHORT_BY_M = 270.0, 0.030
CLAMP_X_M, CLAMP_MASS_KG = 333.25, 2.5
HIGH_SUPPORT, HIGH_BY_M = 7, 0.020
STAGGER_NOISE_M, HEIGHT_NOISE_M, MESSENGER_NOISE_M = 0.010, 0.002, 0.003
GAPS_M = ((150.0, 153.5), (505.0, 508.0))
SPACING_M = (0.05, 3.0)


def as_built(defects: tuple[str, ...] = DEFECTS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The static state of the EN 50318 line with ``defects`` (module docstring).

    Returns
    -------
    x_m : ndarray (n_st,)
        Station positions along the track (m).
    contact_m, messenger_m : ndarray (n_st, 3)
        Static contact wire and messenger node positions (m).
    """
    # the shipped data set was made with the design polyline free of bending; the straight wire's rounding
    # (up to 0.54 mm) would move it by far less than its noise, but this keeps the file reproducible
    sc = load_scenario(bundled_scenario("en50318_2002"), ['line.contact_wire_rest_shape="installed"'])
    line, env = sc.main_line, sc.environment
    align = Alignment.from_params(straight_track(line.length_m + 1.0))
    ocl = build_line(line, env, sc.solver.element_length_m, align, extra_stations_m=(CLAMP_X_M,))
    s = ocl.structure
    rest, load, mass = s.beams.rest_length_m.copy(), s.external_load_N.copy(), s.point_mass.copy()
    preload = s.springs.preload_N.copy()
    x = ocl.station_x_m
    if "dropper_short" in defects:
        k = int(np.argmin(np.abs(x[ocl.dropper_station] - SHORT_DROPPER_X_M)))
        rest[np.flatnonzero(s.beams.group == DROPPER)[k]] -= SHORT_BY_M
    if "heavy_clamp" in defects:
        node = ocl.contact_nodes[int(np.argmin(np.abs(x - CLAMP_X_M)))]
        mass[node, :3] += CLAMP_MASS_KG
        load[DOF_PER_NODE * node + 2] -= CLAMP_MASS_KG * env.gravity_m_s2
    if "support_high" in defects:
        # a ground spring's anchor raised by d pulls its node with k d more (force k (d - u) + preload)
        index = spring_index(stations(line, sc.solver.element_length_m, (CLAMP_X_M,)))
        for spring in (index.steady_arms[HIGH_SUPPORT], index.messenger_supports[HIGH_SUPPORT]):
            preload[spring, 2] += s.springs.stiffness_N_m[spring, 2] * HIGH_BY_M
    built = replace(s, beams=replace(s.beams, rest_length_m=rest), external_load_N=load, point_mass=mass,
                    springs=replace(s.springs, preload_N=preload))
    u = static_equilibrium(built, beam_operators(built)).u.reshape(-1, DOF_PER_NODE)[:, :3]
    xyz = built.positions_m + u
    return x, xyz[ocl.contact_nodes], xyz[ocl.messenger_nodes]


def recording(x_m: np.ndarray, contact_m: np.ndarray, messenger_m: np.ndarray, rng: np.random.Generator,
              defects: tuple[str, ...] = DEFECTS) -> dict[str, np.ndarray]:
    """Samples of the static wires as a recording car takes them (module docstring): columns by header name."""
    low, high = np.log(SPACING_M)
    spacing = np.exp(rng.uniform(low, high, size=int(2 * x_m[-1] / SPACING_M[0])))
    xs = np.cumsum(spacing)
    xs = xs[xs < x_m[-1]]
    for a, b in GAPS_M:
        xs = xs[(xs < a) | (xs > b)]
    noise = STAGGER_NOISE_M if "stagger_noise" in defects else 0.0
    return {
        "x_m": xs,
        "contact_wire_height_m": np.interp(xs, x_m, contact_m[:, 2]) + rng.normal(0.0, HEIGHT_NOISE_M, len(xs)),
        "stagger_m": np.interp(xs, x_m, contact_m[:, 1]) + rng.normal(0.0, 1.0, len(xs)) * noise,
        "messenger_height_m": np.interp(xs, x_m, messenger_m[:, 2]) + rng.normal(0.0, MESSENGER_NOISE_M, len(xs)),
    }


def write(path: Path, columns: dict[str, np.ndarray], defects: tuple[str, ...], seed: int) -> Path:
    """The CSV file: a comment block saying what it is, the header, one row per sample (mm resolution)."""
    head = [f"# The EN 50318:2002 reference line as measured, made by make_en50318_measured.py --seed {seed}"
            + ("" if defects == DEFECTS else " --only " + " ".join(defects)),
            f"# defects: {', '.join(defects) or 'none'} (see the script's docstring)",
            "# x_m: along the track from the first support; heights above rail; stagger + left"]
    rows = [",".join(columns)]
    rows += [f"{x:.3f},{h:.4f},{y:.4f},{m:.4f}" for x, h, y, m in zip(*columns.values())]
    path.write_text("\n".join(head + rows) + "\n", encoding="utf-8")
    return path


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=50318)
    parser.add_argument("--only", nargs="*", choices=DEFECTS, default=list(DEFECTS),
                        help="the defects to keep (none: the line as designed, measured with its noise)")
    parser.add_argument("--out", type=Path, default=HERE / "en50318_measured.csv")
    args = parser.parse_args(argv)
    defects = tuple(d for d in DEFECTS if d in args.only)
    x, contact, messenger = as_built(defects)
    return write(args.out, recording(x, contact, messenger, np.random.default_rng(args.seed), defects), defects,
                 args.seed)


if __name__ == "__main__":
    print(f"wrote {main()}")
