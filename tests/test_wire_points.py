"""The compiled wire points, load vectors and line outputs (``LineSystem.compiled_points``) give the Python
geometry's numbers bit for bit."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from catsim_core.accelerators import compiled_available
from catsim_core.model import build_model
from catsim_core.scenario import bundled_scenario, load_scenario

pytestmark = pytest.mark.skipif(not compiled_available(), reason="needs numba")

_SHORT = ["line.n_spans=4", "operation.end_m=200", "output.statistics_start_m=120", "output.statistics_end_m=180"]


@pytest.mark.parametrize("name, over", [
    # the beams' cubic on a straight wire, steady arms
    ("en50318_2002", _SHORT),
    # the chords: no cubic offset, the smooth wire through the displaced nodes taken with the static ends
    ("en50318_2002", [*_SHORT, 'solver.contact_interpolation="chord"']),
    # a worn wire (the running surface's lift on the contact point)
    ("en50318_2002", [*_SHORT, "line.worn_wire.x_m=[0.0, 100.0, 240.0]",
                      "line.worn_wire.residual_height_mm=[13.2, 10.0, 13.2]"]),
    # two OCLs: wire ends and branches, where an element has no neighbour
    ("koyama2021_crossing", []),
])
def test_compiled_wire_points_are_the_python_ones_bit_for_bit(name, over) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        compiled = build_model(load_scenario(bundled_scenario(name), over)).system.line
    assert compiled.compiled_points
    python = replace(compiled, compiled_points=False)
    n_e = len(compiled.wire_lengths_m)
    missing = (compiled.wire_neighbours < 0).any(axis=1)
    rng = np.random.default_rng(2021)
    # every element with a missing neighbour, and random others
    elements = np.concatenate([np.flatnonzero(missing)[:40], rng.integers(0, n_e, 200)])
    for element in elements.tolist():
        u = rng.normal(0.0, 0.01, compiled.n)
        for s in (0.0, float(rng.uniform()), 1.0):
            for method in ("wire_offset_m", "sliding_offset_m", "wire_point_m"):
                got = getattr(compiled, method)(element, s, u)
                expected = getattr(python, method)(element, s, u)
                assert got.shape == (3,)
                # equal as numbers (a zero may differ in its sign only: 0 * a negative displacement)
                assert np.array_equal(got, expected), (method, element, s, got - expected)
            normal = rng.normal(size=3)
            normal /= np.linalg.norm(normal)
            (dofs, w), (dofs_py, w_py) = (line.contact_element_vector(element, s, normal) for line in (compiled, python))
            assert dofs.dtype == dofs_py.dtype and np.array_equal(dofs, dofs_py) and np.array_equal(w, w_py)
        for got, expected in zip(compiled.support_uplift_and_dropper_force(u),
                                 python.support_uplift_and_dropper_force(u), strict=True):
            assert got.shape == expected.shape and np.array_equal(got, expected)
    # a diverged state: NaN where it is, in the dropper forces too (as np.maximum keeps it)
    u = np.zeros(compiled.n)
    u[compiled.clamp_messenger[0]] = np.nan
    uplift, force = compiled.support_uplift_and_dropper_force(u)
    assert np.isnan(force[0]) and not np.isnan(force[1:]).any() and not np.isnan(uplift).any()
    assert np.array_equal(force, python.support_uplift_and_dropper_force(u)[1], equal_nan=True)
    assert "_point_kernels" in vars(compiled) and "_point_kernels" not in vars(python)  # each took its path
    if name == "koyama2021_crossing":
        assert missing.any()


def test_a_line_that_used_its_compiled_points_pickles_and_uses_them_again() -> None:
    import pickle

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = build_model(load_scenario(bundled_scenario("en50318_2002"), _SHORT))
    line = model.system.line
    u = np.random.default_rng(1).normal(0.0, 0.01, line.n)
    point = line.wire_point_m(10, 0.3, u)
    assert "_point_kernels" in vars(line)
    copy = pickle.loads(pickle.dumps(model))  # the whole model, as a process pool or a cache would send it
    assert "_point_kernels" not in vars(copy.system.line) and copy.system.line.compiled_points
    assert np.array_equal(copy.system.line.wire_point_m(10, 0.3, u), point)
