"""The impedance core: validation errors name field, value and range; categories; conversions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import just_inside, just_outside, near_limit_cases
from hypothesis import given, settings
from hypothesis import strategies as st

from pegimp_ros.core.impedance import (
    CATEGORY_BINS,
    PARAMETER_NAMES,
    RENDERABLE_LIMITS,
    ImpedanceError,
    ImpedanceParameters,
    category_grid,
    category_of,
    validate_array,
    validate_peg,
)

GOOD = (600.0, 600.0, 800.0, 5.0, 120.0, 120.0, 0.7, 0.7)


def with_value(name: str, value: object) -> list[object]:
    values: list[object] = list(GOOD)
    values[PARAMETER_NAMES.index(name)] = value
    return values


@pytest.mark.parametrize("name, value, expected", [
    ("k_x", math.nan, "k_x is NaN; allowed range [50, 1000] N/m"),
    ("k_b", math.inf, "k_b is inf; allowed range [5, 200] Nm/rad"),
    ("k_c", -math.inf, "k_c is -inf"),
    ("zeta_t", -0.2, "zeta_t = -0.2 is negative; allowed range [0.1, 0.9]"),
    ("k_z", 1000.5, "k_z = 1000.5 N/m is outside the renderable range [50, 1000] N/m"),
    ("k_a", 4.0, "k_a = 4 Nm/rad is outside the renderable range [5, 200] Nm/rad"),
    ("zeta_r", 1.0, "zeta_r = 1 is outside the renderable range [0.1, 0.9]"),
    ("k_y", "stiff", "k_y = 'stiff' is not a number"),
    ("k_y", None, "k_y = None is not a number"),
])
def test_every_bad_input_names_field_value_and_range(name, value, expected):
    with pytest.raises(ImpedanceError) as caught:
        ImpedanceParameters.from_sequence(with_value(name, value))
    assert expected in str(caught.value)


def test_unknown_peg_and_wrong_length():
    with pytest.raises(ImpedanceError, match="unknown peg 'octagon'; known pegs: triangle"):
        validate_peg("octagon")
    with pytest.raises(ImpedanceError, match="expected 8 values"):
        ImpedanceParameters.from_sequence(GOOD[:7])
    with pytest.raises(ImpedanceError, match="missing impedance parameter 'zeta_r'"):
        ImpedanceParameters.from_mapping(dict(zip(PARAMETER_NAMES[:7], GOOD)))


def test_limits_are_inclusive_and_tolerate_float_noise():
    low = [RENDERABLE_LIMITS[n].low for n in PARAMETER_NAMES]
    high = [RENDERABLE_LIMITS[n].high for n in PARAMETER_NAMES]
    assert ImpedanceParameters.from_sequence(low).as_tuple() == tuple(low)
    assert ImpedanceParameters.from_sequence(high).as_tuple() == tuple(high)
    ImpedanceParameters.from_sequence(with_value("zeta_t", 0.1 * 9))  # 0.9000000000000001


def test_authors_column_names_and_message_round_trip():
    from pegimp_msgs.msg import ImpedanceParameters as ImpedanceParametersMsg

    authors = dict(zip(("k_x", "k_y", "k_z", "k_A", "k_B", "k_C", "damp_t", "damp_r"), GOOD))
    parameters = ImpedanceParameters.from_mapping(authors)
    assert parameters.as_tuple() == GOOD
    msg = parameters.to_message(ImpedanceParametersMsg)
    assert (msg.k_a, msg.zeta_r) == (5.0, 0.7)
    assert ImpedanceParameters.from_message(msg) == parameters


def test_categories_follow_the_paper_bins():
    assert [category_of("k_x", v) for v in (50, 300, 301, 700, 701, 1000)] == [0, 0, 1, 1, 2, 2]
    assert [category_of("k_c", v) for v in (5, 10, 11, 80, 81, 200)] == [0, 0, 1, 1, 2, 2]
    assert [category_of("zeta_r", v) for v in (0.1, 0.3, 0.4, 0.7, 0.8, 0.9)] == [0, 0, 1, 1, 2, 2]
    assert list(category_grid("zeta_t", 1)) == [0.4, 0.5, 0.6, 0.7]
    assert len(category_grid("k_a", 2)) == 120
    assert ImpedanceParameters(*GOOD).categories() == (1, 1, 2, 0, 2, 2, 1, 1)
    with pytest.raises(ImpedanceError):
        category_of("k_x", 20)
    assert CATEGORY_BINS["k_z"][1].low == 301


def _valid_rows() -> st.SearchStrategy[list[float]]:
    """A valid row; each field anywhere in its range or on / within 0.1 % of a bound."""
    return st.tuples(*(st.one_of(st.floats(RENDERABLE_LIMITS[n].low, RENDERABLE_LIMITS[n].high),
                                 just_inside(n)) for n in PARAMETER_NAMES)).map(list)


def _bad_value(index: int) -> st.SearchStrategy[tuple[int, float]]:
    """``(index, value)``: a value field ``index`` must refuse, most often just outside it."""
    far = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 1e9]),
                    st.floats(1001.0, 1e6), st.floats(-1e6, 0.09))
    return st.tuples(st.just(index), st.one_of(just_outside(PARAMETER_NAMES[index]), far))


def _invalid_rows() -> st.SearchStrategy[list[float]]:
    """A valid row with one or more fields replaced by values outside their own range."""
    bad = st.integers(0, 7).flatmap(_bad_value)
    return st.tuples(_valid_rows(), st.lists(bad, min_size=1, max_size=3)).map(
        lambda pair: [dict(pair[1]).get(i, v) for i, v in enumerate(pair[0])])


def _verdict(values: list[float]) -> bool:
    try:
        ImpedanceParameters.from_sequence(values)
    except ImpedanceError:
        return False
    return True


@pytest.mark.parametrize("name, value, valid", near_limit_cases())
def test_each_bound_of_each_field_holds_just_outside_and_just_inside(name, value, valid):
    """0.1 %, 1e-6 and twice the float tolerance outside each bound are refused, naming the
    field; the bound itself and values just inside are accepted, by both validations."""
    row = with_value(name, value)
    assert bool(validate_array(np.array([row], dtype=float))[0]) is valid
    if valid:
        assert ImpedanceParameters.from_sequence(row).as_dict()[name] == value
    else:
        with pytest.raises(ImpedanceError, match=f"^{name} = .* outside the renderable range"):
            ImpedanceParameters.from_sequence(row)


def test_array_validation_agrees_with_the_value_object():
    seen = {"valid": 0, "invalid": 0, "any": 0}

    @settings(max_examples=300)
    @given(st.one_of(_valid_rows().map(lambda row: (row, True)),
                     _invalid_rows().map(lambda row: (row, False)),
                     st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=8,
                              max_size=8).map(lambda row: (row, None))))
    def check(drawn):
        values, expected = drawn
        valid = _verdict(values)
        if expected is None:  # arbitrary floats: the two validations must agree
            seen["any"] += 1
        else:  # built valid or invalid: both validations must say so
            assert valid is expected, values
            seen["valid" if valid else "invalid"] += 1
        assert bool(validate_array(np.array([values]))[0]) == valid

    check()
    # Both paths really ran.
    assert seen["valid"] >= 30 and seen["invalid"] >= 30 and seen["any"] >= 30, seen


def test_array_validation_rejects_non_finite_values_in_an_otherwise_valid_row():
    row = np.array(GOOD, dtype=float)
    assert validate_array(row[None, :]).all()
    for column in range(len(row)):
        for bad in (np.nan, np.inf, -np.inf):
            rows = row[None, :].copy()
            rows[0, column] = bad
            assert not validate_array(rows)[0], (column, bad)
