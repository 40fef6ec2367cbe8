"""EN 50318:2002 validation in both solver modes, and the two modes agreeing with each other.

Every quantity of ``validation.md`` section 1.1 is a test of its own, asserted against its acceptance range.
Quantities that the current model does not meet are marked ``xfail(strict=True)`` with the measured figure in
the reason: they are reported, not hidden and not loosened; if one starts to pass, the strict xfail fails
and this table must be updated. The inputs are the [S]/[U] values of validation.md (see the scenario file).
"""

from __future__ import annotations

import pytest

from catsim_core.validation import EN50318_2002_RANGES, validate_en50318

pytestmark = pytest.mark.slow

# (mode, speed_km_h, quantity) -> measured value and why it fails; see the closing note of issue 2.
KNOWN_OUT_OF_RANGE: dict[tuple[str, float, str], str] = {
    ("linearized", 250.0, "max_uplift_at_support_mm"): "42.5 mm < 48 mm",
    ("linearized", 300.0, "stat_max_N"): "233.3 N > 230 N",
    ("linearized", 300.0, "max_N"): "228.8 N > 225 N",
    ("linearized", 300.0, "max_uplift_at_support_mm"): "46.3 mm < 55 mm",
    ("nonlinear", 250.0, "max_uplift_at_support_mm"): "42.5 mm < 48 mm",
    ("nonlinear", 300.0, "stat_max_N"): "233.2 N > 230 N",
    ("nonlinear", 300.0, "max_N"): "228.5 N > 225 N",
    ("nonlinear", 300.0, "max_uplift_at_support_mm"): "46.4 mm < 55 mm",
}

_reports: dict[str, dict] = {}


def report(mode: str) -> dict:
    """The validation report of a mode, computed once per test session."""
    if mode not in _reports:
        _reports[mode] = validate_en50318(mode=mode)
    return _reports[mode]


def _case(mode: str, speed: float) -> dict:
    return next(c for c in report(mode)["cases"] if c["speed_km_h"] == speed)


def _params():
    for mode in ("linearized", "nonlinear"):
        for speed, ranges in EN50318_2002_RANGES.items():
            for name in ranges:
                marks = []
                why = KNOWN_OUT_OF_RANGE.get((mode, speed, name))
                if why:
                    marks.append(pytest.mark.xfail(strict=True, reason=f"measured {why}"))
                yield pytest.param(mode, speed, name, marks=marks, id=f"{mode}-{speed:.0f}-{name}")


@pytest.mark.parametrize(("mode", "speed", "name"), list(_params()))
def test_quantity_in_acceptance_range(mode: str, speed: float, name: str) -> None:
    low, high = EN50318_2002_RANGES[speed][name]
    q = _case(mode, speed)["quantities"][name]
    assert (q["min"], q["max"]) == (low, high)
    assert low <= q["value"] <= high, f"{name} = {q['value']:.4g} outside [{low}, {high}]"


@pytest.mark.parametrize("speed", [250.0, 300.0])
def test_case_discretisation_is_the_specified_one(speed: float) -> None:
    case = _case("linearized", speed)
    assert case["element_length_m"] <= 0.25
    assert case["dt_s"] == 0.001
    assert case["static_uplift_N"] == 120.0


@pytest.mark.parametrize("speed", [250.0, 300.0])
def test_modes_agree(speed: float) -> None:
    """Issue 2: mean within 1 %, standard deviation and maximum uplift within 5 %; issue 12: the contact loss
    within 0.2 percentage points (measured 0.00 and 0.00 % at both speeds; with the chords and the damper's
    rate at a wire point 0.00 and 0.00 %, 0.83 and 0.83 %; with the pointwise in-element kink 0.46 and 0.46 %,
    2.15 and 2.29 %; 0.46 against 2.72 % and 2.15 against 6.25 % while the nonlinear mode accepted steps that
    broke the law)."""
    lin = _case("linearized", speed)["quantities"]
    nl = _case("nonlinear", speed)["quantities"]

    def rel(name: str) -> float:
        return abs(nl[name]["value"] - lin[name]["value"]) / abs(lin[name]["value"])

    assert rel("mean_N") <= 0.01
    assert rel("std_N") <= 0.05
    assert rel("max_uplift_at_support_mm") <= 0.05
    assert abs(nl["contact_loss_percent"]["value"] - lin["contact_loss_percent"]["value"]) <= 0.2


@pytest.mark.parametrize("mode", ["linearized", "nonlinear"])
def test_mean_force_equals_mean_uplift(mode: str) -> None:
    """Momentum balance: over the window the mean contact force is the static uplift (120 N, no aerodynamic
    force) up to the change of the pantograph's momentum and the contact losses, here within 2 %."""
    for speed in (250.0, 300.0):
        mean = _case(mode, speed)["quantities"]["mean_N"]["value"]
        assert abs(mean - 120.0) <= 0.02 * 120.0
