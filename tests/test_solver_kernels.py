"""The line-wide passes of a step: compiled kernels against LAPACK/numpy, and the choice between them.

The banded sweeps must solve ``U^T y = r`` and ``U x = y`` for the Cholesky factor ``S = U^T U``: the test
puts ``S x = r`` itself in the assertion, with the factor of a random SPD banded matrix. The Newmark
update is checked against its defining relations ``a' = c0 du - c2 v - c3 a`` and
``v' = c1 du - c4 v - c5 a``. A whole run with either implementation must give the same contact force.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.linalg import lapack

from catsim_core.params import ParameterError
from catsim_core.scenario import bundled_scenario, load_scenario
from catsim_core.simulation import simulate
from catsim_core.solver import kernels as kernels_module
from catsim_core.solver.kernels import LineKernels, compiled_available
from catsim_core.solver.state import PantographInputs

needs_numba = pytest.mark.skipif(not compiled_available(), reason="numba not installed")
KINDS = ["numpy", pytest.param("compiled", marks=needs_numba)]


def _spd_band(n: int, kd: int, seed: int = 3) -> tuple[sp.csr_matrix, np.ndarray]:
    """A random SPD matrix of half-bandwidth kd and its upper band Cholesky factor (LAPACK storage)."""
    rng = np.random.default_rng(seed)
    diags = [rng.uniform(-1.0, 1.0, n - k) for k in range(1, kd + 1)]
    off = sp.diags(diags, list(range(1, kd + 1)), shape=(n, n))
    s = (off + off.T + sp.eye(n) * (2.0 * kd + 1.0)).tocsr()  # diagonally dominant, so SPD
    up = sp.triu(s).tocoo()
    ab = np.zeros((kd + 1, n), order="F")
    ab[kd + up.row - up.col, up.col] = up.data
    factor, info = lapack.dpbtrf(ab, lower=0)
    assert info == 0
    return s, factor


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("kd", [1, 2, 3, 4, 7, 20, 23])  # the compiled sweeps: plain below 3, register tail from 3
def test_sweeps_solve_the_banded_system(kind: str, kd: int) -> None:
    n = 500
    s, factor = _spd_band(n, kd)
    k = LineKernels(factor, kind)  # type: ignore[arg-type]
    r = np.random.default_rng(1).standard_normal(n)
    x = k.backward(k.forward(r).copy())
    np.testing.assert_allclose(s @ x, r, rtol=0.0, atol=1e-12 * np.abs(r).max())


@pytest.mark.parametrize("kind", KINDS)
def test_forward_window_equals_the_full_sweep_of_a_vector_that_starts_there(kind: str) -> None:
    n, kd, start, length = 400, 11, 137, 90
    _s, factor = _spd_band(n, kd)
    k = LineKernels(factor, kind)  # type: ignore[arg-type]
    w = np.zeros(n)
    w[start:start + 5] = [1.0, -2.0, 0.5, 3.0, 1.5]
    full = k.forward(w).copy()
    np.testing.assert_array_equal(full[:start], 0.0)  # forward substitution needs nothing before the start
    window = k.forward_window(start, w[start:start + length])
    np.testing.assert_allclose(window, full[start:start + length], rtol=0.0, atol=1e-14)


@pytest.mark.parametrize("kind", KINDS)
def test_update_follows_the_newmark_relations(kind: str) -> None:
    n = 300
    _s, factor = _spd_band(n, 3)
    k = LineKernels(factor, kind)  # type: ignore[arg-type]
    rng = np.random.default_rng(5)
    u, v, a, ks_u, ks_v, ks_a, u_new, rhs, mass = (rng.standard_normal(n) for _ in range(9))
    old = [x.copy() for x in (u, v, a, ks_u, ks_v, ks_a)]
    c0, c1, c2, c3, c4, c5 = 4.0e6, 2.0e3, 4.0e3, 1.0, 1.0, 2.5e-4  # any constants: the relations are linear
    s_mass, s_stiff = 4.1e6, 1.3
    nu, nv, na, nku, nkv, nka = k.update(u_new, rhs, mass, s_mass, s_stiff, (u, v, a, ks_u, ks_v, ks_a),
                                         (c0, c1, c2, c3, c4, c5), True)
    du = u_new - old[0]
    np.testing.assert_allclose(nu, u_new, rtol=1e-15)
    np.testing.assert_allclose(na, c0 * du - c2 * old[1] - c3 * old[2], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(nv, c1 * du - c4 * old[1] - c5 * old[2], rtol=1e-12, atol=1e-12)
    ks_new = (rhs - s_mass * mass * u_new) / s_stiff
    np.testing.assert_allclose(nku, ks_new, rtol=1e-12, atol=1e-9)
    dk = ks_new - old[3]
    np.testing.assert_allclose(nkv, c1 * dk - c4 * old[4] - c5 * old[5], rtol=1e-11, atol=1e-6)
    np.testing.assert_allclose(nka, c0 * dk - c2 * old[4] - c3 * old[5], rtol=1e-11, atol=1e-3)


@needs_numba
@pytest.mark.parametrize("name, over", [
    # slack droppers and dropper re-solves
    ("en50318_2002", ["operation.start_m=240", "operation.end_m=300", "output.statistics_start_m=250",
                      "output.statistics_end_m=290"]),
    # droppers slack in the static state (play), taut ones pulling against it
    ("en50318_2002_minus30K", ["operation.start_m=240", "operation.end_m=290", "output.statistics_start_m=250",
                               "output.statistics_end_m=280"]),
    # a 3D panhead: several contact pairs at once on two lines, horns, stoppers
    ("koyama2021_crossing", ["operation.start_m=112", "operation.end_m=118", "output.statistics_start_m=113",
                             "output.statistics_end_m=117"]),
    # the nonlinear mode: the step solved with frozen states in every Newton iteration
    ("en50318_2002", ["operation.start_m=240", "operation.end_m=270", "output.statistics_start_m=245",
                      "output.statistics_end_m=265", "solver.mode=nonlinear"]),
])
@needs_numba
def test_compiled_and_numpy_runs_give_the_same_contact_force(name, over) -> None:
    # the compiled kernels run the whole step's solve (_compiled.solve_step) and the small problems as
    # machine code, the numpy ones the Python step with LAPACK: the same step, summed in another order
    path = bundled_scenario(name)
    runs = {kind: simulate(load_scenario(path, over + [f"solver.kernels={kind}"])) for kind in ("numpy", "compiled")}
    # every pantograph's contact force, in total and per OCL, one column each
    forces = {kind: np.column_stack([r.history.contact_force_N,
                                     r.history.line_contact_force_N.reshape(len(r.history.t_s), -1)])
              for kind, r in runs.items()}
    for f_np, f_c in zip(forces["numpy"].T, forces["compiled"].T, strict=True):
        np.testing.assert_allclose(f_c, f_np, rtol=0.0, atol=1e-7 * max(np.abs(f_np).max(), 1.0))
    assert runs["numpy"].counters == runs["compiled"].counters


def test_compiled_kernels_without_numba_are_refused_naming_the_field(monkeypatch) -> None:
    import catsim_core.scenario as scenario_module

    monkeypatch.setattr(scenario_module, "compiled_available", lambda: False)
    monkeypatch.setattr(kernels_module, "compiled_available", lambda: False)
    with pytest.raises(ParameterError, match=r"kernels.*compiled.*numba"):
        load_scenario(bundled_scenario("en50318_2002"), ["solver.kernels=compiled"])
    assert kernels_module.resolve_kernels("auto") == "numpy"


@needs_numba
def test_compiled_cable_correction_equals_the_sparse_one() -> None:
    # d(u) = K_c0 u + f_cable(u_s + u) - f_cable(u_s): second order in u, so it is checked at small and
    # large displacements, against the assembled K_c0 and the scatter of the exact bar forces
    from catsim_core.model import build_model
    from catsim_core.solver.nonlinear import CableCorrection

    model = build_model(load_scenario(bundled_scenario("en50318_2002"), ["solver.mode=nonlinear"]))
    cable = model.line.cable
    assert cable is not None
    reference = CableCorrection(cable, model.n, compiled=False)
    fused = CableCorrection(cable, model.n, compiled=True)
    rng = np.random.default_rng(11)
    for scale_m in (1e-4, 1e-2):
        u = scale_m * rng.standard_normal(model.n)
        sparse = cable.k_cable @ u + reference.cable_force(u) - reference.f_static
        np.testing.assert_array_equal(reference(u), sparse)
        compiled = fused(u)
        # rounding of the large terms K_b D ~ EA / L0 |u| that cancel: about 1e-15 of them
        scale_N = float(np.max(model.ocl.structure.beams.ea_N / model.ocl.structure.beams.rest_length_m)) * scale_m
        np.testing.assert_allclose(compiled, sparse, rtol=0.0, atol=1e-12 * scale_N * 100)


@needs_numba
def test_a_newton_iterations_passes_are_the_numpy_expressions() -> None:
    """``iterate``: d(u), the next right-hand side r + d(u) and the weighted change max |d(u) - d_prev| w,
    compiled as numpy computes them; NaN in d gives NaN."""
    from catsim_core.model import build_model
    from catsim_core.solver.nonlinear import CableCorrection

    model = build_model(load_scenario(bundled_scenario("en50318_2002"), ["solver.mode=nonlinear"]))
    assert model.line.cable is not None
    rng = np.random.default_rng(5)
    u, d_prev, r_pred = (s * rng.standard_normal(model.n) for s in (1e-3, 1.0, 10.0))
    weight = rng.uniform(1e-8, 1e-6, model.n)
    results = []
    for compiled in (False, True):
        corr = CableCorrection(model.line.cable, model.n, compiled=compiled)
        d_out, rhs_out = np.empty(model.n), np.empty(model.n)
        change = corr.iterate(u, d_prev, r_pred, weight, d_out, rhs_out)
        np.testing.assert_array_equal(rhs_out, r_pred + d_out)
        assert change == np.max(np.abs(d_out - d_prev) * weight)
        bad = u.copy()
        bad[model.line.cable.ends.max()] = np.nan  # a translation of a beam's end
        assert np.isnan(corr.iterate(bad, d_prev, r_pred, weight, d_out, rhs_out))
        results.append(change)
    assert results[1] == pytest.approx(results[0], rel=1e-9)


@needs_numba
def test_compiled_kernels_are_cached_per_user_wherever_the_sources_sit(tmp_path):
    # an FMU extracts catsim_core into a new folder at every instantiation, with new file times: a kernel
    # compiled from one copy must be loaded, not compiled again, by another copy of the same sources
    import os
    import shutil
    import subprocess
    import sys
    import time
    from pathlib import Path

    import catsim_core

    code = ("import numpy as np; from catsim_core.solver.kernel_cache import use_user_cache; "
            "assert use_user_cache(); from catsim_core.solver import _compiled as c; "
            "z = np.zeros(2); i = np.zeros(1, np.int64); b = np.zeros(1, bool); "
            "c.slack_clamps(z, i, i, z[:1], z[:1], b, b.copy()); "
            "print(c.slack_clamps._cache._cache_path, sum(c.slack_clamps.stats.cache_hits.values()))")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "user-cache")
    runs = []
    for name in ("first", "second"):
        copy = tmp_path / name
        shutil.copytree(Path(catsim_core.__file__).parent, copy / "catsim_core",
                        ignore=shutil.ignore_patterns("__pycache__"))
        later = time.time() + len(runs) * 100.0  # the second copy's files are newer, as after an extraction
        for f in (copy / "catsim_core").rglob("*.py"):
            os.utime(f, (later, later))
        out = subprocess.run([sys.executable, "-c", code], env={**env, "PYTHONPATH": str(copy)},
                             capture_output=True, text=True, check=True, cwd=tmp_path).stdout.split()
        runs.append((out[0], int(out[1])))
    from catsim_core.solver.kernel_cache import source_stamp

    stamp = source_stamp(tmp_path / "first" / "catsim_core" / "solver" / "_compiled.py")
    cache = str(tmp_path / "user-cache" / "catsim" / "numba" / f"solver-{stamp[:16]}")
    assert runs == [(cache, 0), (cache, 1)]  # compiled by the first copy, loaded by the second


def _stepped_en_line(steps: int):
    """Model, compiled linearized stepper and its state after ``steps`` steps on the EN 50318 line."""
    from catsim_core.model import build_model
    from catsim_core.solver.linearized import LinearizedStepper

    over = ["operation.start_m=240", "operation.end_m=300", "output.statistics_start_m=250",
            "output.statistics_end_m=290", "solver.kernels=compiled"]
    model = build_model(load_scenario(bundled_scenario("en50318_2002"), over))
    stepper = LinearizedStepper(model.system)
    st = stepper.initial_state()
    for _ in range(steps):
        stepper.step(st, [PantographInputs()])
    return model, stepper, st


@needs_numba
def test_the_update_forms_the_predictor_a_restored_state_forms_afresh() -> None:
    # the compiled update forms the next step's predictor in its pass; a state restored from a copy (an FMU's
    # fmi2SetFMUstate) forms it with the predictor kernel: both must give the same bits, or a restored run
    # would not repeat the run it was saved from
    _model, stepper, st = _stepped_en_line(40)
    assert st.predictor_ready  # the update formed it, in the state's own array
    restored = st.copy()
    assert not restored.predictor_ready and restored.rhs is not st.rhs
    fused = stepper.line_predictor(st).copy()
    afresh = stepper.line_predictor(restored)
    np.testing.assert_array_equal(afresh, fused)
    # used once: the step consumes it
    assert not st.predictor_ready
    # and the restored state's next step is the original's, bit for bit
    stepper.step(st, [PantographInputs()])
    u_continued = st.u.copy()
    stepper.step(restored, [PantographInputs()])
    np.testing.assert_array_equal(restored.u, u_continued)


@needs_numba
def test_a_state_changed_by_hand_and_marked_gets_its_predictor_afresh() -> None:
    # a state changed in place (as the State docstring asks: predictor_ready = False) gets the predictor of its
    # new values, and two states stepped by one stepper keep their own predictors
    model, stepper, st = _stepped_en_line(5)
    other = st.copy()
    stepper.step(other, [PantographInputs()])  # another state's step must not touch st's predictor
    assert st.predictor_ready
    kept = st.rhs.copy()
    np.testing.assert_array_equal(stepper.line_predictor(st.copy()), kept)
    st.u += 1e-4
    st.predictor_ready = False
    got = stepper.line_predictor(st).copy()
    expected = stepper.kernels.predictor(model.mass, st.u, st.v, st.a, st.ks_u, st.ks_v, st.ks_a,
                                         stepper.predictor_coefficients, out=np.empty(model.n))
    np.testing.assert_array_equal(got, expected)


def test_a_kernels_cache_stamp_covers_the_sources_it_compiles_from(tmp_path) -> None:
    # the step solve holds the compiled active-set law solver in its cache entry: editing active_set.py (or the
    # contact search's contact.py, or the wire points' wire_shape.py) must give _compiled.py's kernels another
    # stamp, or a stale solve would run
    import shutil
    from pathlib import Path

    import catsim_core
    from catsim_core.solver.kernel_cache import source_stamp

    copy = tmp_path / "catsim_core"
    shutil.copytree(Path(catsim_core.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__"))
    kernel = copy / "solver" / "_compiled.py"
    stamps = [source_stamp(kernel)]
    for edited in (copy / "solver" / "active_set.py", copy / "contact.py", copy / "wire_shape.py", kernel):
        edited.write_text(edited.read_text() + "\n# edited\n")
        stamps.append(source_stamp(kernel))
    assert len(set(stamps)) == 5
    assert source_stamp(kernel) == stamps[-1]  # and it is a stamp: the same sources give the same one


# -- the two-sided (twisted) factor ------------------------------------------------------------------------


def _twisted(n: int, kd: int, seed: int = 3):
    from catsim_core.solver.twisted import TwistedCholesky

    s, factor = _spd_band(n, kd, seed)
    return s, factor, TwistedCholesky(s, factor)


@pytest.mark.parametrize("kind, threads", [("numpy", 1), pytest.param("compiled", 1, marks=needs_numba),
                                           pytest.param("compiled", 2, marks=needs_numba)])
@pytest.mark.parametrize("n, kd", [(500, 1), (501, 3), (500, 4), (503, 7), (500, 20), (333, 23), (14, 1)])
def test_two_sided_sweeps_solve_the_banded_system_as_the_one_sided_cholesky(kind: str, threads: int, n: int,
                                                                               kd: int) -> None:
    # S = F F^T with F eliminated from both ends towards a middle block: S x = r, and x is LAPACK's one-sided
    # Cholesky solution (dpbtrs) to rounding; the forward solve is F^-1 r, so |F^-1 r|^2 = r^T S^-1 r
    s, factor = _spd_band(n, kd)
    k = LineKernels(factor, kind, "two_sided", threads, s)  # type: ignore[arg-type]
    assert k.layout == "two_sided" and k.twisted is not None and 0 < k.twisted.m < n - kd
    r = np.random.default_rng(1).standard_normal(n)
    y = k.forward(r).copy()
    x = k.backward(y).copy()
    np.testing.assert_allclose(s @ x, r, rtol=0.0, atol=1e-12 * np.abs(r).max())
    one_sided = lapack.dpbtrs(factor, r, lower=0)[0]
    np.testing.assert_allclose(x, one_sided, rtol=0.0, atol=1e-14 * np.abs(one_sided).max())
    assert y @ y == pytest.approx(r @ one_sided, rel=1e-13)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("factor_kind", ["one_sided", "two_sided"])
def test_a_load_on_no_free_dof_has_an_empty_window(kind: str, factor_kind: str) -> None:
    # an element held at both ends has no reduced DOF: its window is empty, not read from past an array's end
    s, factor, _tw = _twisted(60, 3)
    k = LineKernels(factor, kind, factor_kind, 1, s)  # type: ignore[arg-type]
    start, z = k.window(np.zeros(0, np.int64), np.zeros(0), 25)
    assert (start, len(z)) == (0, 0)
    if kind == "compiled" and factor_kind == "two_sided":  # the kernel itself, as a pair's vectors call it (PairVectors)
        from catsim_core.solver import _compiled

        start, z = _compiled.twisted_window(k.compiled_factor, np.zeros(0, np.int64), np.zeros(0), 25)
        assert (start, len(z)) == (0, 0)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("kd", [3, 11])
def test_two_sided_windows_are_the_forward_solve_where_it_is_not_zero(kind: str, kd: int) -> None:
    # a load in the top part spreads down to the middle block, one in the bottom part up to it, one that
    # touches the middle fills it and stops there: outside its window F^-1 w is zero (or below the dropped
    # tail), inside it the window is F^-1 w; the compliances z_k . z_l are w_k^T S^-1 w_l
    n = 400
    s, factor, tw = _twisted(n, kd)
    k = LineKernels(factor, kind, "two_sided", 1, s)  # type: ignore[arg-type]
    m = tw.m
    firsts = [0, 9, m - 60, m - kd - 3, m - kd, m - 2, m, m + kd - 2, m + kd, m + kd + 1, m + 70, n - 5]
    loads, windows = [], []
    rng = np.random.default_rng(4)
    for first in firsts:
        for length in (1_000, 25):
            dofs = np.arange(first, min(first + 4, n))
            w = np.zeros(n)
            w[dofs] = rng.standard_normal(len(dofs))
            start, z = k.window(dofs, w[dofs], length)
            assert len(z) <= k.window_capacity(length)
            full = k.forward(w).copy()
            np.testing.assert_allclose(z, full[start:start + len(z)], rtol=0.0, atol=1e-15 * np.abs(full).max())
            outside = np.concatenate([full[:start], full[start + len(z):]])
            if length > n:  # nothing dropped: exactly zero outside
                np.testing.assert_array_equal(outside, 0.0)
            if length > n:  # every chain reaches the middle block: the window runs from the load to it
                assert (start, start + len(z)) == (min(dofs[0], m), max(dofs[-1] + 1, m + kd))
            elif dofs[-1] + length < m:  # far above the middle: the load's rows down the top chain
                assert (start, len(z)) == (dofs[0], length)
            elif dofs[0] - length > m + kd:  # far below it: up the bottom chain
                assert (start, start + len(z)) == (dofs[-1] + 1 - length, dofs[-1] + 1)
            if length > n:  # the compliances of the windows with nothing dropped
                loads.append(w)
                windows.append((start, z))
    from catsim_core.solver.condensation import gram

    np.testing.assert_allclose(gram(windows), np.array(loads) @ np.linalg.solve(s.toarray(), np.array(loads).T),
                               rtol=1e-12, atol=1e-14)


@needs_numba
@pytest.mark.parametrize("threads", [1, 2])
def test_two_sided_runs_give_the_one_sided_contact_force(threads: int, monkeypatch) -> None:
    # EN 50318 from 240 to 300 m: the pantograph runs into the middle of the line, where its contact windows
    # hold the two-sided factor's middle block; slack droppers and re-solves on the way. The contact force
    # within 1e-9 of its peak of the one-sided factor's (the windows' dropped tails differ, below 1e-10)
    from catsim_core.solver import _compiled
    from catsim_core.solver.twisted import TwistedCholesky

    over = ["operation.start_m=240", "operation.end_m=300", "output.statistics_start_m=250",
            "output.statistics_end_m=290"]
    path = bundled_scenario("en50318_2002")
    one = simulate(load_scenario(path, over + ["solver.factor=one_sided"]))
    middle = []
    window, fused = TwistedCholesky.window, _compiled.cubic_load_window

    def spy(self, dofs, weights, length, compiled=None):
        middle.append(self.window_extent(int(dofs.min()), int(dofs.max()), length)[4])
        return window(self, dofs, weights, length, compiled)

    def fused_spy(*args):  # a contact's window made in one call with its load (PairVectors.of)
        dofs, w, start, z = fused(*args)
        fac = args[6]
        m, kd = fac[14], fac[10].shape[0]
        middle.append(start <= m and start + len(z) >= m + kd)
        return dofs, w, start, z

    monkeypatch.setattr(TwistedCholesky, "window", spy)
    monkeypatch.setattr(_compiled, "cubic_load_window", fused_spy)
    two = simulate(load_scenario(path, over + ["solver.factor=two_sided", f"solver.threads={threads}"]))
    assert sum(middle) > 100, (sum(middle), len(middle))  # contact windows held the middle block
    peak = np.abs(one.history.contact_force_N).max()
    np.testing.assert_allclose(two.history.contact_force_N, one.history.contact_force_N, rtol=0.0, atol=1e-9 * peak)
    assert two.counters == one.counters


def test_two_threads_need_the_two_sided_factor_and_the_compiled_kernels() -> None:
    path = bundled_scenario("en50318_2002")
    with pytest.raises(ParameterError, match=r"threads.*2.*one_sided"):
        load_scenario(path, ["solver.threads=2", "solver.factor=one_sided"])
    with pytest.raises(ParameterError, match=r"threads.*2.*numpy"):
        load_scenario(path, ["solver.threads=2", "solver.kernels=numpy"])
    with pytest.raises(ParameterError, match=r"threads"):
        load_scenario(path, ["solver.threads=3"])


@needs_numba
def test_two_models_on_two_threads_each_in_two_python_threads_do_not_interfere() -> None:
    # solver.threads = 2 keeps no state outside its stepper: two steppers stepping at once in two Python
    # threads (as an importer may run two FMU instances) give the bits of one stepping alone
    import threading

    from catsim_core.model import build_model
    from catsim_core.solver.linearized import LinearizedStepper

    scenario = load_scenario(bundled_scenario("en50318_2002"), ["solver.threads=2"])
    system = build_model(scenario).system
    steppers = [LinearizedStepper(system) for _ in range(3)]
    states = [s.initial_state() for s in steppers]
    inputs = [PantographInputs()]

    def run(i: int) -> None:
        for _ in range(100):
            steppers[i].step(states[i], inputs)

    run(0)
    threads = [threading.Thread(target=run, args=(i,)) for i in (1, 2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    np.testing.assert_array_equal(states[1].u, states[0].u)
    np.testing.assert_array_equal(states[2].u, states[0].u)
    assert states[1].step == states[2].step == 100


@needs_numba
@pytest.mark.parametrize("name, over", [
    # a 3D panhead with strips and horns under two OCLs
    ("koyama2021_crossing", ["operation.start_m=112", "operation.end_m=118", "output.statistics_start_m=113",
                             "output.statistics_end_m=117"]),
    # a worn wire: the running surface's lift enters the gaps before the nearest pair is chosen
    ("en50318_2002", ["line.n_spans=4", "operation.end_m=200", "output.statistics_start_m=120",
                      "output.statistics_end_m=180", "line.worn_wire.x_m=[0.0, 100.0, 240.0]",
                      "line.worn_wire.residual_height_mm=[13.2, 10.0, 13.2]"]),
])
def test_the_compiled_search_finds_the_python_searchs_pairs_bit_for_bit(name, over) -> None:
    # _compiled.panhead_pairs runs the search after the candidates in one call: the same pairs, in the same
    # order, with the same numbers, for displaced lines and panheads and base poses off nominal
    import warnings

    from catsim_core.model import build_model
    from catsim_core.solver.linearized import LinearizedStepper
    from catsim_core.solver.search import ContactSearch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        system = build_model(load_scenario(bundled_scenario(name), over)).system
    stepper = LinearizedStepper(system)
    assert stepper.kernels.kind == "compiled"
    python = ContactSearch(system, stepper.kinematics, stepper.kernels)
    python._compiled = None  # the Python search, as the numpy kernels run it
    static_lever = stepper.initial_state().head_reference_m - [p.model.base_height_m for p in system.pantographs]
    rng = np.random.default_rng(50318)
    compared = 0
    seen: set = set()
    for _ in range(40):
        u = rng.normal(0.0, 0.01, system.line.n)
        pose = (0.0, float(rng.normal(0.0, 0.05)), float(rng.normal(0.0, 0.01)), 0.0, 0.0)
        x = float(system.plan.pantograph_x_m(0)[0] + rng.uniform(0.0, 6.0))
        for i, ps in enumerate(system.pantographs):
            q = rng.normal(0.0, 0.01, ps.model.n_dof)
            lever = float(static_lever[i] + rng.uniform(-0.02, 0.02))
            got = stepper.search.pairs(i, x, u, q, lever, pose)
            expected = python.pairs(i, x, u, q, lever, pose)
            assert [(p.line, p.part, p.element, p.s, p.pan_element, p.r, p.gap_m) for p in got] == \
                [(p.line, p.part, p.element, p.s, p.pan_element, p.r, p.gap_m) for p in expected]
            for a, b in zip(got, expected, strict=True):
                assert np.array_equal(a.normal, b.normal)
            compared += len(got)
            seen.update((p.line, p.part) for p in got)
    assert compared >= 30  # most trials found pairs (a few random states leave the wire beside the panhead)
    assert {w for w, _ in seen} == set(range(len(system.line.line_names)))  # pairs on every OCL


def _blas_counts() -> list[int]:
    from threadpoolctl import threadpool_info

    return [lib["num_threads"] for lib in threadpool_info()
            if lib["user_api"] == "blas" and lib["num_threads"] is not None]


@pytest.mark.parametrize("kind", KINDS)
def test_a_step_puts_blas_on_one_thread_only_with_the_numpy_kernels(kind: str) -> None:
    # LAPACK's banded solve slows down on a second thread; the compiled steps call no threaded routine, and an
    # FMU would pay the limit's inquiry and changes at every fmi2DoStep for nothing
    from threadpoolctl import threadpool_limits

    from catsim_core.model import build_model
    from catsim_core.solver.stepping import advance, make_stepper

    over = ["operation.start_m=240", "operation.end_m=300", "output.statistics_start_m=250",
            "output.statistics_end_m=290", f"solver.kernels={kind}"]
    stepper = make_stepper(build_model(load_scenario(bundled_scenario("en50318_2002"), over)).system)
    st = stepper.initial_state()
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_counts()
        if not before:
            pytest.skip("threadpoolctl finds no BLAS library here")
        seen = []
        solve = stepper.condensation.solve

        def spy(*args, **kwargs):
            seen.append(_blas_counts())
            return solve(*args, **kwargs)

        stepper.condensation.solve = spy
        advance(stepper, st, [PantographInputs()], 2)
        assert seen == ([[1] * len(before)] * 2 if kind == "numpy" else [before] * 2)
        assert _blas_counts() == before


def test_one_blas_thread_inside_restores_the_counts_after_and_asks_nothing_when_nested() -> None:
    from threadpoolctl import threadpool_info, threadpool_limits

    from catsim_core.solver.blas import OneBlasThread

    def counts() -> list[int]:
        return [lib["num_threads"] for lib in threadpool_info()
                if lib["user_api"] == "blas" and lib["num_threads"] is not None]

    with threadpool_limits(limits=2, user_api="blas"):
        before = counts()
        if not before:
            pytest.skip("threadpoolctl finds no BLAS library here")
        assert max(before) == 2
        blas = OneBlasThread()
        with blas:
            assert set(counts()) <= {1}
            asked = []
            for lib in blas._libs:  # a nested entry leaves the libraries alone
                lib.get_num_threads = lambda lib=lib: asked.append(lib) or 1
            with blas:
                assert set(counts()) <= {1}
            assert asked == []
            for lib in blas._libs:
                del lib.get_num_threads
            assert set(counts()) <= {1}
        assert counts() == before
