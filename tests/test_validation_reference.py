"""Validation against the user's own reference: a reference file's scenario and ranges, and measured sections.

The cases are a short EN 50318 line (3 spans, 0.5 m elements, 2 ms steps): each run takes about a second.
The ranges are this state's own values (to the last digit), so a reference built from them passes, and one
with a single range moved fails on exactly that quantity.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from catsim_core.params import ParameterError, toml_value
from catsim_core.validation import QUANTITIES, validate_en50318, validate_measured

SCENARIO = """[scenario]
base = "en50318_2002"
line.n_spans = 3
operation.start_m = 30.0
operation.end_m = 120.0
output.statistics_start_m = 50.0
output.statistics_end_m = 100.0
solver.element_length_m = 0.5
solver.time_step_s = 0.002
"""


def _ranges_file(path: Path, ranges: dict[float, dict[str, tuple[float, float]]]) -> Path:
    text = 'standard = "my reference"\n' + SCENARIO
    for speed, quantities in ranges.items():
        text += f"\n[[ranges]]\nspeed_km_h = {speed!r}\n"
        text += "".join(f"{q} = [{toml_value(lo)}, {toml_value(hi)}]\n" for q, (lo, hi) in quantities.items())
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def own_values(tmp_path_factory) -> dict[float, dict[str, float]]:
    """This state's values of every quantity at 250 and 300 km/h (a reference that accepts anything)."""
    wide = {q: (-1e9, 1e9) for q in QUANTITIES}
    path = _ranges_file(tmp_path_factory.mktemp("wide") / "wide.toml", {250.0: wide, 300.0: wide})
    report = validate_en50318(reference=path)
    assert report["pass"] and report["reference"] == str(path)
    return {c["speed_km_h"]: {q: v["value"] for q, v in c["quantities"].items()} for c in report["cases"]}


def test_a_reference_of_this_states_own_values_passes(own_values, tmp_path):
    path = _ranges_file(tmp_path / "own.toml", {s: {q: (v, v) for q, v in vals.items()} for s, vals in own_values.items()})
    report = validate_en50318(reference=path)
    assert report["pass"] and report["standard"] == "my reference"
    assert [c["speed_km_h"] for c in report["cases"]] == [250.0, 300.0]
    prov = report["cases"][0]["inputs_provenance"]
    assert set(prov) == {"C", "S", "U", "D", "untagged"} and prov["S"] > 0 and prov["U"] > 0


def test_a_moved_range_fails_on_exactly_that_quantity(own_values, tmp_path):
    ranges = {s: {q: (v, v) for q, v in vals.items()} for s, vals in own_values.items()}
    std = own_values[300.0]["std_N"]
    ranges[300.0]["std_N"] = (std + 1.0, std + 2.0)
    report = validate_en50318(reference=_ranges_file(tmp_path / "moved.toml", ranges))
    assert not report["pass"]
    failed = [(c["speed_km_h"], q) for c in report["cases"] for q, v in c["quantities"].items() if not v["pass"]]
    assert failed == [(300.0, "std_N")]


def test_measured_sections_with_tolerances(own_values, tmp_path):
    """Two sections of one run at 250 km/h: the first's figures measured as this state's values of its window
    (within tolerances), the second's mean given 10 N too high with a 1 N tolerance: only that one fails."""
    first = validate_measured(_sections(tmp_path / "probe.toml", [(50.0, 100.0, {}), (60.0, 90.0, {})]))
    mean_a = first["cases"][0]["quantities"]["mean_N"]["value"]
    mean_b = first["cases"][1]["quantities"]["mean_N"]["value"]
    std_a = first["cases"][0]["quantities"]["std_N"]["value"]
    assert mean_a == pytest.approx(own_values[250.0]["mean_N"], rel=1e-12)  # the same window as the scenario's
    path = _sections(tmp_path / "measured.toml", [
        (50.0, 100.0, {"mean_N": f"{{value = {mean_a!r}, tolerance = 0.5}}",
                       "std_N": f"{{value = {std_a!r}, tolerance_percent = 1.0}}"}),
        (60.0, 90.0, {"mean_N": f"{{value = {mean_b + 10.0!r}, tolerance = 1.0}}",
                      "max_uplift_at_support_mm": "[0.0, 1000.0]"})])
    report = validate_measured(path)
    assert [c["pass"] for c in report["cases"]] == [True, False]
    bad = report["cases"][1]["quantities"]["mean_N"]
    assert bad["measured"] == pytest.approx(mean_b + 10.0) and (bad["min"], bad["max"]) == pytest.approx(
        (mean_b + 9.0, mean_b + 11.0))
    assert report["cases"][1]["quantities"]["max_uplift_at_support_mm"]["pass"]
    assert json.dumps(report)  # JSON-ready


def _sections(path: Path, sections) -> Path:
    text = 'standard = "line test"\n' + SCENARIO
    for k, (a, b, figures) in enumerate(sections):
        text += (f'\n[[sections]]\nname = "section {k + 1}"\nspeed_km_h = 250.0\nstatistics_start_m = {a!r}\n'
                 f"statistics_end_m = {b!r}\n")
        text += "".join(f"{q} = {v}\n" for q, v in figures.items()) or "".join(
            f"{q} = [-1e9, 1e9]\n" for q in QUANTITIES)
    path.write_text(text)
    return path


def test_bad_reference_files_name_what_is_wrong(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENARIO + "\n[[ranges]]\nspeed_km_h = 250.0\nmeen_N = [1.0, 2.0]\n")
    with pytest.raises(ParameterError, match=r"\[\[ranges\]\] 1: unknown quantity 'meen_N'; allowed: .*mean_N"):
        validate_en50318(reference=bad)
    bad.write_text(SCENARIO + "\n[[ranges]]\nspeed_km_h = 250.0\nmean_N = [120.0, 110.0]\n")
    with pytest.raises(ParameterError, match=r"mean_N = \[120.0, 110.0\] must be a range \[min, max\] with min <= max"):
        validate_en50318(reference=bad)
    bad.write_text('standard = "x"\n[[ranges]]\nspeed_km_h = 250.0\n')
    with pytest.raises(ParameterError, match=r"needs a \[scenario\] table"):
        validate_en50318(reference=bad)


def test_a_reference_that_would_check_less_than_it_says_is_refused(tmp_path, monkeypatch):
    """Before, a second [[ranges]] at the same speed replaced the first (whose failing range then went unchecked)
    and an entry without quantities passed with 'all 0 quantities in range'; a bad speed in the last entry, or a
    section window too short to hold a sample, was found only after the cases before it had run. Each is now
    refused before any case runs."""
    from catsim_core import validation

    ran = []
    monkeypatch.setattr(validation, "simulate", lambda *a, **k: ran.append(a) or pytest.fail("a case ran"))
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENARIO + "\n[[ranges]]\nspeed_km_h = 250.0\nmean_N = [0.0, 1.0]\n"
                   "\n[[ranges]]\nspeed_km_h = 250\nmean_N = [110.0, 130.0]\n")
    with pytest.raises(ParameterError, match=r"\[\[ranges\]\] 2: speed_km_h = 250 repeats an earlier entry's speed"):
        validate_en50318(reference=bad)
    bad.write_text(SCENARIO + "\n[[ranges]]\nspeed_km_h = 250.0\n")
    with pytest.raises(ParameterError, match=r"\[\[ranges\]\] 1 gives no quantity to check; give one or more of "
                                             r"mean_N"):
        validate_en50318(reference=bad)
    bad.write_text(SCENARIO + "\n[[ranges]]\nspeed_km_h = 250.0\nmean_N = [0.0, 1.0]\n"
                   "\n[[ranges]]\nspeed_km_h = 500.0\nmean_N = [0.0, 1.0]\n")
    with pytest.raises(ParameterError, match=r"operation.speed_km_h = 500.0 km/h is not allowed"):
        validate_en50318(reference=bad)
    sections = _sections(tmp_path / "sections.toml", [(60.0, 90.0, {}), (70.0, 70.05, {})])
    with pytest.raises(ParameterError, match=r"\[\[sections\]\] 2: the window 70 .. 70.05 m must be at least one "
                                             r"step's travel long, 0.1389 m"):
        validate_measured(sections)
    assert ran == []


def test_the_inputs_provenance_is_the_same_however_the_scenario_table_is_written(tmp_path):
    """A reference's [scenario] as one table, as [scenario.line] tables, or as dotted keys at the top: the same
    count, its own presag value counted from it (untagged here) and none of the [[ranges]] or labels."""
    from catsim_core.scenario import bundled_scenario
    from catsim_core.validation import input_provenance

    shipped = input_provenance({}, bundled_scenario("en50318_2002"))
    forms = {
        "table": '[scenario]\nbase = "en50318_2002"\nline.presag_m = 0.05\n',
        "subtable": 'standard = "x"\nscenario.base = "en50318_2002"\n[scenario.line]\npresag_m = 0.05\n',
        "dotted": 'scenario.base = "en50318_2002"\nscenario.line.presag_m = 0.05\n',
    }
    counts = {}
    for name, text in forms.items():
        path = tmp_path / f"{name}.toml"
        path.write_text(text + '\n[[ranges]]\nspeed_km_h = 250.0\nmean_N = [0.0, 1000.0]  # [S] a range\n')
        counts[name] = input_provenance({"base": "en50318_2002"}, path, reference=True)
    assert counts["table"] == counts["subtable"] == counts["dotted"]
    # the shipped presag_m is tagged: the reference's untagged value replaces it
    assert counts["table"]["untagged"] == shipped["untagged"] + 1
    assert sum(counts["table"].values()) == sum(shipped.values())


class _Ran(Exception):
    """Raised by a stand-in for simulate: the scenario a case would have run."""


def test_a_references_own_scenario_values_are_taken_or_refused_by_name(tmp_path, monkeypatch):
    """The reference's own solver.mode is taken when --mode is not given (it was replaced by linearized); its
    own operation.speed_km_h is refused (each entry gives the speed); a refused entry speed is named with its
    entry and file; a [scenario] without base is told so; a negative tolerance is refused whatever the value."""
    from catsim_core import validation

    def caught(scenario, **_):
        raise _Ran(scenario)

    monkeypatch.setattr(validation, "simulate", caught)
    ranges = "\n[[ranges]]\nspeed_km_h = 250.0\nmean_N = [0.0, 1000.0]\n"
    ref = tmp_path / "ref.toml"
    ref.write_text(SCENARIO + 'solver.mode = "nonlinear"\n' + ranges)
    with pytest.raises(_Ran) as ran:
        validate_en50318(reference=ref)
    assert ran.value.args[0].solver.mode == "nonlinear"
    with pytest.raises(_Ran) as ran:
        validate_en50318(reference=ref, mode="linearized")
    assert ran.value.args[0].solver.mode == "linearized"
    ref.write_text(SCENARIO + "operation.speed_km_h = 280.0\n" + ranges)
    with pytest.raises(ParameterError, match=r"scenario.operation.speed_km_h = 280.0 is not allowed in a reference "
                                             r"file: each \[\[ranges\]\] entry gives its speed_km_h"):
        validate_en50318(reference=ref)
    ref.write_text(SCENARIO + ranges.replace("250.0", "0.0"))
    with pytest.raises(ParameterError, match=r"\[\[ranges\]\] 1: speed_km_h = 0.0 is not allowed: > 0 km/h"):
        validate_en50318(reference=ref)
    ref.write_text(SCENARIO + ranges.replace("250.0", "500.0"))
    with pytest.raises(ParameterError) as err:
        validate_en50318(reference=ref)
    assert str(err.value).startswith("[[ranges]] 1: speed_km_h = 500.0 gives operation.speed_km_h = 500.0 km/h is "
                                     "not allowed")
    assert str(err.value).endswith(f"[in {ref}]") and str(err.value).count("[in ") == 1
    ref.write_text("[scenario]\nline.n_spans = 3\n" + ranges)
    with pytest.raises(ParameterError, match=r"the reference's \[scenario\] has no base"):
        validate_en50318(reference=ref)
    sections = _sections(tmp_path / "sections.toml", [(60.0, 90.0, {"mean_N": "{value = 0.0, tolerance_percent = -5.0}"})])
    with pytest.raises(ParameterError, match=r"\[\[sections\]\] 1: mean_N: tolerance_percent = -5.0 is not allowed: "
                                             r">= 0"):
        validate_measured(sections)


def test_measured_sections_need_no_window_of_the_base_scenario(tmp_path, monkeypatch):
    """The base scenario's own evaluation window (240 .. 360 m) lies beyond this reference's run (30 .. 120 m):
    a measured validation, which uses the sections' windows only, runs with them."""
    from catsim_core import validation

    def caught(scenario, **_):
        raise _Ran(scenario)

    monkeypatch.setattr(validation, "simulate", caught)
    path = _sections(tmp_path / "s.toml", [(60.0, 90.0, {"mean_N": "[0.0, 1000.0]"}), (50.0, 70.0, {"std_N": "[0.0, 99.0]"})])
    path.write_text("\n".join(ln for ln in path.read_text().splitlines() if not ln.startswith("output.")) + "\n")
    with pytest.raises(_Ran) as ran:
        validate_measured(path)
    out = ran.value.args[0].output
    assert (out.statistics_start_m, out.statistics_end_m) == (50.0, 90.0)
    bad = _sections(tmp_path / "b.toml", [(60.0, 90.0, {"mean_N": "[0.0, 1000.0]"}), (100.0, 130.0, {})])
    for with_window in (True, False):  # the section is named whether or not the base's window fits the run
        if not with_window:
            bad.write_text("\n".join(ln for ln in bad.read_text().splitlines() if not ln.startswith("output.")))
        with pytest.raises(ParameterError, match=r"\[\[sections\]\] 2: the window 100 .. 130 m must lie inside the "
                                                 r"run 30 .. 120 m"):
            validate_measured(bad)


def test_the_shipped_case_is_not_told_it_lacks_a_base():
    """The hint about a missing base is for a reference's [scenario]; the shipped case's own file has none."""
    with pytest.raises(ParameterError) as err:
        validate_en50318(mode="bogus")
    assert "solver.mode" in str(err.value) and "no base" not in str(err.value)
