import argparse

import pytest

from fume_hil.options import integer, number


@pytest.mark.parametrize(
    ("parse", "text", "value"),
    [
        (number(), "1e3", 1000.0),
        (number(0.5, 1.0), "1", 1.0),
        (number(above=0.0), "0.001", 0.001),
        (number(0.0), "0", 0.0),
        (integer(0), "0x1f", 31),
        (integer(1, 99), "99", 99),
    ],
)
def test_a_value_in_range_is_taken(parse, text, value):
    assert parse(text) == value


@pytest.mark.parametrize(
    ("parse", "text", "says"),
    [
        (number(), "nan", "nan is not a finite number"),
        (number(), "-inf", "-inf is not a finite number"),
        (number(), "abc", "'abc' is not a number"),
        (number(0.5, 1.0), "5", "5 is outside 0.5..1"),
        (number(above=0.0), "0", "0 is not above 0"),
        (number(0.0), "-1e-9", "-1e-9 is below 0"),
        (integer(0), "-1", "-1 is below 0"),
        (integer(0), "1.5", "'1.5' is not a whole number"),
        (integer(1, 65535), "70000", "70000 is outside 1..65535"),
    ],
)
def test_a_value_out_of_range_says_what_is_wrong(parse, text, says):
    with pytest.raises(argparse.ArgumentTypeError) as refused:
        parse(text)
    assert str(refused.value) == says
