"""The experiment schema is derived from the tables' dataclasses and the controllers' signatures."""

from __future__ import annotations

import inspect
from typing import Literal

import pytest

from fjr_pin import control
from fjr_pin.cli import schema
from fjr_pin.exceptions import ConfigError

Mode = Literal["a", "b"]


@pytest.mark.parametrize(
    ("annotation", "good", "bad"),
    [
        ("int", [3, -1], [1.5, True, "3"]),
        ("float", [1.5, 2], [True, "x", [1.0]]),
        ("bool", [True, False], [1, "true"]),
        ("ArrayLike", [1.0, [1.0, 2]], ["x", [1.0, "a"], [[1.0]]]),
        ("float | list[float] | None", [1.0, [1.0]], ["x"]),
        ("list[str]", [["a", "b"], []], ["a", [1]]),
        ("float | list[float] | list[list[float]]", [[[1.0, 0.0], [0.0, 1.0]]], [[[1.0, "x"]]]),
        ('Literal["x", "y"]', ["x", "y"], ["z", 1]),
        ("Mode", ["a", "b"], ["c"]),
        ("float | str", [1.0, "auto"], [[1.0]]),
    ],
)
def test_kind_of_accepts_exactly_its_toml_values(annotation, good, bad) -> None:  # type: ignore[no-untyped-def]
    """Each annotation admits the TOML values of its type and refuses the others."""
    kind = schema.kind_of(annotation, {"Mode": Mode}, "test")
    assert all(kind.accepts(v) for v in good)
    assert not any(kind.accepts(v) for v in bad)


def test_unknown_annotation_is_a_schema_error() -> None:
    """An annotation with no TOML kind is refused, naming where it came from."""
    with pytest.raises(ConfigError, match=r"Widget\(x=\.\.\.\).*TOML_KINDS"):
        schema.kind_of("SomeObject", {}, "Widget(x=...)")


def test_controller_keys_come_from_the_signatures() -> None:
    """[controller] keys of each type are exactly the class's keyword-only parameters
    (runner-set ones aside), with the class's defaults."""
    for type_name, cls in schema.CONTROLLER_CLASSES.items():
        params = inspect.signature(cls.__init__).parameters
        own = {n for n, p in params.items() if p.kind is inspect.Parameter.KEYWORD_ONLY}
        keys = set(schema.CONTROLLERS[type_name])
        assert own - set(schema._RUNNER_SET) <= keys, type_name
    # LinearHinf forwards **kwargs to HinfTrackingController, minus `degree`
    assert set(schema.CONTROLLERS["linear"]) == set(schema.CONTROLLERS["hinf"]) - {"degree"}
    assert schema.CONTROLLERS["hinf"]["degree"] == "auto"
    assert schema.CONTROLLERS["motor-pd"]["proportional_gain"] == 100.0


def test_a_new_controller_keyword_needs_no_second_edit() -> None:
    """A keyword added to a controller subclass appears in its derived schema."""

    class Tweaked(control.MotorPD):
        def __init__(self, robot, reference, *, spring_gain: float = 0.5, **kwargs):  # type: ignore[no-untyped-def]
            super().__init__(robot, reference, **kwargs)

    keys = schema._keywords(Tweaked)
    assert "spring_gain" in keys and "proportional_gain" in keys
    param, namespace = keys["spring_gain"]
    assert schema.kind_of(param.annotation, namespace, "Tweaked").accepts(0.7)
