"""Parameter tables (mbc_plant.ros_params.ParamSpec): what is accepted, what is refused."""

from __future__ import annotations

import array

import pytest

from mbc_plant.ros_params import ParameterOverrideError, ParamKind, ParamSpec, coerce, format_value

NAMES = ParamSpec(name="arms", default=("L363", "L500"), kind=ParamKind.NAMES,
                  choices=("L363", "L500"), description="Arms.")
DOUBLES = ParamSpec(name="grid", default=None, kind=ParamKind.DOUBLES, float_range=(0.0, 5.0),
                    description="A grid.")
DOUBLE = ParamSpec(name="t_r_s", default=3.0, float_range=(0.001, 60.0), description="t_r.")
FILES = ParamSpec(name="arm_file", default=(), kind=ParamKind.NAMES, description="Files.")
CHOICE = ParamSpec(name="executor", default="events", choices=("events", "single"),
                   description="Executor.")


@pytest.mark.parametrize(("spec", "value", "expected"), [
    (NAMES, "L363", ("L363",)),
    (NAMES, " L363 , L500 ", ("L363", "L500")),
    (NAMES, ["L500", "L363"], ("L500", "L363")),
    (NAMES, ["L363,L500"], ("L363", "L500")),
    (FILES, [], ()),
    (FILES, ["a.yaml"], ("a.yaml",)),
    (DOUBLES, None, None),
    (DOUBLES, [2], (2.0,)),
    (DOUBLES, array.array("q", [1, 2]), (1.0, 2.0)),
    (DOUBLES, [0.5, 5.0], (0.5, 5.0)),
    (DOUBLE, 3, 3.0),
    (DOUBLE, 0.5, 0.5),
    (CHOICE, "single", "single"),
])
def test_accepted_values_are_coerced(spec: ParamSpec, value: object, expected: object) -> None:
    got = coerce(spec, value, node_name="n")
    assert got == expected
    if isinstance(expected, tuple) and spec is DOUBLES:
        assert all(type(v) is float for v in got)
    if spec is DOUBLE:
        assert type(got) is float


@pytest.mark.parametrize(("spec", "value", "needle"), [
    (NAMES, "L363,L999", "parameter arms = L363,L999 names 'L999', not one of L363, L500"),
    (NAMES, "L363,", "has an empty name"),
    (NAMES, [], "has an empty name"),
    (FILES, "", "has an empty name"),
    (NAMES, 3, "is not a list of names"),
    (NAMES, [1, 2], "is not a list of names"),
    (DOUBLES, 2.0, "parameter grid = 2.0 is not an array"),
    (DOUBLES, "1,2", "is not an array"),
    (DOUBLES, [True], "has True, not a number"),
    (DOUBLES, [float("nan")], "has nan, not finite"),
    (DOUBLES, [6], "has 6 outside the range; allowed: an array of numbers"),
    (DOUBLE, True, "parameter t_r_s = true is not a number"),
    (DOUBLE, "fast", "is not a number"),
    (DOUBLE, 61, "is outside the range; allowed: a number, range [0.001, 60]"),
    (DOUBLE, float("inf"), "must be finite"),
    (CHOICE, "multi", "parameter executor = 'multi' is not one of events, single"),
])
def test_refused_values_name_the_parameter_and_what_is_allowed(
        spec: ParamSpec, value: object, needle: str) -> None:
    with pytest.raises(ParameterOverrideError) as caught:
        coerce(spec, value, node_name="n")
    assert needle in str(caught.value)
    assert str(caught.value).startswith("node n: ")


def test_dynamically_typed_parameters_must_be_read_only() -> None:
    with pytest.raises(ValueError, match="must be read-only"):
        ParamSpec(name="x", default=1.0, read_only=False, description="X.")
    assert not ParamSpec(name="n", default=1, read_only=False, description="N.").read_only


def test_descriptor_carries_range_constraints_and_typing() -> None:
    descriptor = DOUBLE.descriptor()
    assert descriptor.read_only and descriptor.dynamic_typing
    assert (descriptor.floating_point_range[0].from_value,
            descriptor.floating_point_range[0].to_value) == (0.001, 60.0)
    assert descriptor.additional_constraints == "range [0.001, 60]"
    jobs = ParamSpec(name="jobs", default=1, int_range=(1, 16), description="Jobs.").descriptor()
    assert not jobs.dynamic_typing and jobs.integer_range[0].to_value == 16
    assert CHOICE.descriptor().additional_constraints == "one of: events, single"


@pytest.mark.parametrize(("value", "text"), [
    (None, "unset"), (True, "true"), ("", '""'), ("zstd", "zstd"), (3.0, "3.0"),
    (("L363", "L500"), "[L363, L500]"), ([1, 2], "[1, 2]"), (7, "7"),
])
def test_values_are_shown_in_ros_spelling(value: object, text: str) -> None:
    assert format_value(value) == text
