"""Tests of the TOML -> frozen parameter dataclass loader (catsim_core.params)."""

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import pytest

from catsim_core.params import (
    ParameterError,
    apply_overrides,
    describe,
    load_dataclass,
    load_toml,
    merge_tables,
    param,
    parameter_error,
    to_dict,
)


@dataclass(frozen=True)
class Wire:
    tension_N: float = param(unit="N", min=0, min_exclusive=True, doc="wire tension")
    mass_per_length_kg_m: float = param(1.35, unit="kg/m", min=0, min_exclusive=True, doc="mass per length")


@dataclass(frozen=True)
class Pan:
    mass_kg: float = param(unit="kg", min=0, min_exclusive=True, doc="head mass")
    position_m: float = param(0.0, unit="m", min=0, doc="distance behind the leading pantograph")
    static_uplift_N: float = param(120.0, unit="N", min=0, max=300, doc="static uplift force")


@dataclass(frozen=True)
class Line:
    name: str = param(doc="line name")
    contact: Wire = param(doc="contact wire")
    pans: tuple[Pan, ...] = param(doc="pantographs")
    mode: Literal["linear", "nonlinear"] = param("linear", doc="solver mode")
    n_spans: int = param(10, unit="-", min=1, doc="number of spans")
    stagger_m: tuple[float, ...] = param((0.2, -0.2), unit="m", min=-0.4, max=0.4, doc="stagger")
    damping_ratio: float | None = param(None, unit="-", min=0, max=1, doc="modal damping ratio")
    trace: bool = param(False, doc="write a trace")

    def check(self) -> None:
        for i in range(1, len(self.pans)):
            if self.pans[i].position_m <= self.pans[i - 1].position_m:
                raise parameter_error(f"pans[{i}].position_m", self.pans[i].position_m, "m",
                                      f"must be > pans[{i - 1}].position_m = {self.pans[i - 1].position_m} m")


def line_table() -> dict:
    return {
        "name": "test line",
        "contact": {"tension_N": 20000.0},
        "pans": [{"mass_kg": 7.0}, {"mass_kg": 8.0, "position_m": 200}],
        "mode": "nonlinear",
        "n_spans": 12,
    }


def load_error(table: dict, **kwargs) -> ParameterError:
    with pytest.raises(ParameterError) as info:
        load_dataclass(Line, table, **kwargs)
    return info.value


def test_valid_load_with_defaults_and_coercion():
    line = load_dataclass(Line, line_table())
    assert line.contact == Wire(tension_N=20000.0, mass_per_length_kg_m=1.35)
    assert line.pans[1] == Pan(mass_kg=8.0, position_m=200.0, static_uplift_N=120.0)
    assert isinstance(line.pans[1].position_m, float)  # int accepted for float, converted
    assert line.mode == "nonlinear" and line.n_spans == 12 and line.damping_ratio is None
    assert line.stagger_m == (0.2, -0.2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        line.name = "other"


def test_unknown_key_names_path_source_allowed_keys_and_suggestion():
    table = line_table()
    table["contact"]["tensoin_N"] = 1.0
    err = load_error(table, path="line", source="scenarios/x.toml")
    assert err.key == "line.contact.tensoin_N" and err.source == "scenarios/x.toml"
    msg = str(err)
    assert "line.contact.tensoin_N" in msg and "did you mean tension_N?" in msg
    assert "tension_N, mass_per_length_kg_m" in msg and "[in scenarios/x.toml]" in msg


def test_a_replaced_key_says_what_took_its_place():
    from catsim_core.scenario import bundled_scenario, load_scenario

    with pytest.raises(ParameterError) as info:
        load_scenario(bundled_scenario("en50318_2002"), ["solver.newton_tolerance_N=0.01"])
    assert info.value.key == "solver.newton_tolerance_N"
    assert str(info.value).startswith("solver.newton_tolerance_N is no longer a key: the Newton iterations stop on "
                                      "the out-of-balance force divided by the iteration matrix's diagonal, "
                                      "solver.newton_tolerance_m (m, default 2e-9")


def test_unknown_key_without_close_match_has_no_suggestion():
    table = line_table() | {"zzz": 1}
    assert "did you mean" not in str(load_error(table))


def test_missing_required_names_key_unit_and_doc():
    table = line_table()
    del table["pans"][0]["mass_kg"]
    msg = str(load_error(table))
    assert "pans[0].mass_kg" in msg and "kg" in msg and "head mass" in msg


def test_negative_value_message():
    table = line_table()
    table["contact"]["tension_N"] = -16000.0
    err = load_error(table, path="line", source="scenarios/x.toml")
    assert str(err) == ("line.contact.tension_N = -16000.0 N is out of range: must be > 0 N (wire tension)"
                        " [in scenarios/x.toml]")
    assert err.value == -16000.0


def test_upper_bound_and_interval_message():
    table = line_table()
    table["pans"][0]["static_uplift_N"] = 400
    assert "must be >= 0 N and <= 300 N" in str(load_error(table))


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_rejected(value):
    table = line_table()
    table["contact"]["tension_N"] = value
    assert "contact.tension_N" in str(load_error(table)) and "finite" in str(load_error(table))


def test_bool_for_float_rejected():
    table = line_table()
    table["contact"]["tension_N"] = True
    msg = str(load_error(table))
    assert "contact.tension_N = true" in msg and "must be a number in N" in msg


def test_int_field_rejects_fraction_and_bool_accepts_integral_float():
    assert load_dataclass(Line, line_table() | {"n_spans": 3.0}).n_spans == 3
    for bad in (2.5, True):
        assert "must be an integer" in str(load_error(line_table() | {"n_spans": bad}))
    assert "must be >= 1" in str(load_error(line_table() | {"n_spans": 0}))


def test_str_and_bool_types_checked():
    assert "must be a string" in str(load_error(line_table() | {"name": 3}))
    assert "must be true or false" in str(load_error(line_table() | {"trace": 1}))


def test_array_of_tables_path_in_messages():
    table = line_table()
    table["pans"][1]["mass_kg"] = -1
    err = load_error(table)
    assert err.key == "pans[1].mass_kg" and "pans[1].mass_kg = -1 kg" in str(err)
    assert "must be an array" in str(load_error(line_table() | {"pans": {"mass_kg": 1.0}}))
    assert "must be a table" in str(load_error(line_table() | {"contact": 3}))


def test_number_array_checks_each_element():
    assert load_dataclass(Line, line_table() | {"stagger_m": [0, 0.3]}).stagger_m == (0.0, 0.3)
    err = load_error(line_table() | {"stagger_m": [0.1, 0.5]})
    assert err.key == "stagger_m[1]" and "<= 0.4 m" in str(err)


def test_literal_choices_listed():
    msg = str(load_error(line_table() | {"mode": "quadratic"}))
    assert 'mode = "quadratic"' in msg and '"linear", "nonlinear"' in msg


def test_choices_metadata():
    @dataclass(frozen=True)
    class Solver:
        order: int = param(2, choices=(1, 2), doc="scheme order")

    assert load_dataclass(Solver, {"order": 1}).order == 1
    with pytest.raises(ParameterError, match=r"order = 3 is not allowed: must be one of 1, 2"):
        load_dataclass(Solver, {"order": 3})


def test_optional_field_given_and_checked():
    assert load_dataclass(Line, line_table() | {"damping_ratio": 0.02}).damping_ratio == 0.02
    assert "damping_ratio = 2" in str(load_error(line_table() | {"damping_ratio": 2}))


def test_check_hook_error_is_located_in_file():
    table = line_table()
    table["pans"][1]["position_m"] = 0
    err = load_error(table, path="line", source="x.toml")
    assert err.key == "line.pans[1].position_m" and err.source == "x.toml"
    assert str(err).startswith("line.pans[1].position_m = 0.0 m is not allowed: must be > pans[0]")
    assert str(err).endswith("[in x.toml]")


def test_load_toml(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text('name = "a"\n[contact]\ntension_N = 1.5e4\n')
    assert load_toml(good) == {"name": "a", "contact": {"tension_N": 15000.0}}


def test_load_toml_missing_file_and_directory(tmp_path):
    with pytest.raises(ParameterError, match="scenario file not found: .*nope.toml"):
        load_toml(tmp_path / "nope.toml")
    with pytest.raises(ParameterError, match="directory"):
        load_toml(tmp_path)


def test_load_toml_syntax_error_has_file_and_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "a"\n[contact]\ntension_N = \n')
    with pytest.raises(ParameterError) as info:
        load_toml(bad)
    assert "bad.toml" in str(info.value) and "line 3" in str(info.value)


def test_apply_overrides_values_and_paths():
    table = {"operation": {"speed_km_h": 200}, "pantographs": [{"static_uplift_N": 90}, {}]}
    new = apply_overrides(table, [
        "operation.speed_km_h=250", 'line.name="x"', "solver.mode=nonlinear", "solver.dt_s = 2.5e-4",
        "pantographs[0].static_uplift_N=100", "pantographs[1]={static_uplift_N = 80}", "output.plot=true",
        "line.stagger_m=[0.2, -0.2]",
    ])
    assert new["operation"]["speed_km_h"] == 250 and isinstance(new["operation"]["speed_km_h"], int)
    assert new["line"] == {"name": "x", "stagger_m": [0.2, -0.2]}
    assert new["solver"] == {"mode": "nonlinear", "dt_s": 2.5e-4}
    assert new["pantographs"] == [{"static_uplift_N": 100}, {"static_uplift_N": 80}]
    assert new["output"]["plot"] is True
    assert table == {"operation": {"speed_km_h": 200}, "pantographs": [{"static_uplift_N": 90}, {}]}


@pytest.mark.parametrize("override, why", [
    ("operation.speed_km_h", "no '='"),
    ("=3", "empty key"),
    ("a.b=", "empty value"),
    ("pantographs[2].static_uplift_N=1", "out of range"),
    ("missing[0].x=1", "is not an array"),
    ("operation.speed_km_h.x=1", "operation.speed_km_h is not a table"),
    ("pantographs.1.static_uplift_N=1", "pantographs is an array (2 elements): index it, as in pantographs[1]"),
    ("pantographs.static_uplift_N=1", "as in pantographs[0].static_uplift_N"),
    ("pantographs.0.strips[1].z=1", "as in pantographs[0].strips[1].z"),
    ("pantographs.5.x=1", "pantographs is an array (2 elements): index 5 is out of range"),
    ("a..b=1", "malformed"),
    ('a="unterminated', "invalid TOML value"),
])
def test_apply_overrides_errors_name_the_override(override, why):
    table = {"operation": {"speed_km_h": 200}, "pantographs": [{}, {}]}
    with pytest.raises(ParameterError) as info:
        apply_overrides(table, [override])
    assert f'"{override}"' in str(info.value) and why in str(info.value)


def test_merge_tables_merges_tables_and_replaces_everything_else():
    base = {"line": {"n_spans": 10, "wire": {"type": "a", "tension_N": 1.0}}, "pans": [{"m": 1}, {"m": 2}],
            "mode": "linear"}
    changes = {"line": {"wire": {"tension_N": 2.0}}, "pans": [{"m": 3}], "extra": {"k": 1}}
    merged = merge_tables(base, changes)
    assert merged == {"line": {"n_spans": 10, "wire": {"type": "a", "tension_N": 2.0}}, "pans": [{"m": 3}],
                      "mode": "linear", "extra": {"k": 1}}
    assert base["line"]["wire"]["tension_N"] == 1.0 and len(base["pans"]) == 2  # inputs untouched
    merged["extra"]["k"] = 5
    assert changes["extra"]["k"] == 1  # a deep copy


def test_to_dict_round_trip():
    line = load_dataclass(Line, line_table() | {"damping_ratio": 0.05})
    plain = to_dict(line)
    assert plain["pans"][1] == {"mass_kg": 8.0, "position_m": 200.0, "static_uplift_N": 120.0}
    assert isinstance(plain["stagger_m"], list)
    assert load_dataclass(Line, plain) == line
    no_damping = load_dataclass(Line, line_table())
    assert "damping_ratio" not in to_dict(no_damping)
    assert load_dataclass(Line, to_dict(no_damping)) == no_damping


def test_describe_rows():
    rows = {row["name"]: row for row in describe(Line)}
    assert rows["contact.tension_N"] == {"name": "contact.tension_N", "type": "float", "unit": "N",
                                         "default": None, "required": True, "range": "> 0 N",
                                         "doc": "wire tension"}
    assert rows["pans"]["type"] == "array of tables" and rows["pans[].static_uplift_N"]["default"] == 120.0
    assert rows["mode"]["type"] == 'one of "linear", "nonlinear"'
    assert rows["stagger_m"]["default"] == [0.2, -0.2] and not rows["damping_ratio"]["required"]


def test_typed_values_load_as_their_overrides_do() -> None:
    """load_scenario(values=...) (an FMU's parameters) gives the scenario the same text overrides give, and a
    bad key is refused naming it, as an override's is."""
    from catsim_core.scenario import bundled_scenario, load_scenario

    en = bundled_scenario("en50318_2002")
    typed = load_scenario(en, values={"operation.speed_km_h": 250.0, "pantographs[0].static_uplift_N": 100.0})
    text = load_scenario(en, ["operation.speed_km_h=250.0", "pantographs[0].static_uplift_N=100.0"])
    assert typed == text
    assert typed.operation.speed_km_h == 250.0 and typed.pantographs[0].static_uplift_N == 100.0
    with pytest.raises(ParameterError, match="speed_km_h"):
        load_scenario(en, values={"operation.speed_km_h": -5.0})
    with pytest.raises(ParameterError, match=r"pantographs\[3\]"):
        load_scenario(en, values={"pantographs[3].static_uplift_N": 100.0})


def test_a_whole_number_beyond_any_float_is_refused_by_name():
    """TOML and --set read 1 followed by 400 zeros as an int; a float field without a maximum passed the range
    check and then float() raised OverflowError, a traceback. Now the loader's message, with the number's size."""
    t = line_table()
    t["contact"]["tension_N"] = 10**400
    err = load_error(t)
    assert str(err) == "contact.tension_N = 1e400 (a whole number) N is too large: must be a finite number (wire tension)"
    assert err.key == "contact.tension_N"


def test_a_line_override_on_a_scenario_of_lines_says_to_index_them():
    """``line.presag_m`` on a scenario with [[lines]] made a [line] table beside them, and the loader then said
    'missing required key line.n_spans'; now the override is refused with the key to use."""
    table = {"lines": [{"name": "a"}, {"name": "b"}]}
    with pytest.raises(ParameterError, match=r"this scenario has \[\[lines\]\], not \[line\]: give the OCL's index, "
                                             r"lines\[0\]\.presag_m"):
        apply_overrides(table, ["line.presag_m=0.01"])
    assert "line" not in table
