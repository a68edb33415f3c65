"""``Range``: the one statement of a setting's bounds, as a check and as pydantic bounds."""

import math

import pytest
from pydantic import BaseModel, Field, ValidationError

from haptwin.ranges import Range

OPEN = Range(0.0, 0.3, low_open=True, unit="m")
CLOSED = Range(-1.0, 1.0)


@pytest.mark.parametrize(
    "bound, value, inside",
    [
        (OPEN, 0.0, False),
        (OPEN, 1e-9, True),
        (OPEN, 0.3, True),
        (OPEN, 0.30001, False),
        (CLOSED, -1.0, True),
        (CLOSED, -1.0001, False),
        (CLOSED, 1, True),
        (CLOSED, True, False),  # a TOML/JSON boolean is not a number
        (CLOSED, math.nan, False),
        (Range(-math.inf, math.inf), math.inf, False),
        (CLOSED, "0.5", False),
    ],
)
def test_a_value_is_inside_exactly_when_the_bounds_say(bound, value, inside):
    assert (value in bound) is inside


def test_it_reads_as_an_interval_with_its_unit():
    assert str(OPEN) == "(0, 0.3] m" and str(CLOSED) == "[-1, 1]"


def test_pydantic_refuses_what_the_range_refuses():
    class Body(BaseModel):
        d: float = Field(**OPEN.pydantic())

    for value in (0.0, 1e-9, 0.3, 0.31):
        try:
            Body(d=value)
            accepted = True
        except ValidationError:
            accepted = False
        assert accepted is (value in OPEN)
