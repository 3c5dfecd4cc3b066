"""The exploration region: parsed from text with units, checked, and grown around a bounding box."""

from __future__ import annotations

import numpy as np
import pytest

from hapticli.errors import InputError
from hapticli.record.explore import Region


def test_parse_takes_metres_and_units() -> None:
    region = Region.parse("0.2,-0.1,0,40cm,100mm,0.15")
    np.testing.assert_allclose(region.lo, [0.2, -0.1, 0.0])
    np.testing.assert_allclose(region.hi, [0.4, 0.1, 0.15])
    np.testing.assert_allclose(region.center, [0.3, 0.0, 0.075])
    np.testing.assert_allclose(region.size, [0.2, 0.2, 0.15])
    np.testing.assert_allclose(Region.parse(region.text()).hi, region.hi)


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("1,2,3", "6 lengths"),
        ("nan,0,0,1,1,1", "'nan'"),
        ("inf,0,0,1,1,1", "'inf'"),
        ("0,0,0,0,1,1", "empty or inverted along x"),
        ("0,1,0,1,0,1", "empty or inverted along y"),
        ("0,0,-0.1,1,1,0", "below the table"),
        ("0,0,0,1,,1", "6 lengths"),
        ("", "6 lengths"),
    ],
)
def test_parse_refuses_bad_boxes_naming_the_parameter(text: str, says: str) -> None:
    with pytest.raises(InputError) as error:
        Region.parse(text, "--region")
    message = str(error.value)
    assert message.startswith("--region: ") and says in message and "\n" not in message


def test_around_grows_the_bounds_and_reaches_down_to_the_table() -> None:
    region = Region.around(np.array([[0.2, -0.05, 0.01], [0.3, 0.05, 0.1]]))
    np.testing.assert_allclose(region.lo, [0.17, -0.08, 0.0])
    np.testing.assert_allclose(region.hi, [0.33, 0.08, 0.13])
    assert region.contains(np.array([[0.25, 0.0, 0.05], [0.35, 0.0, 0.05]])).tolist() == [True, False]
