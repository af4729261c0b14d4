"""Several controllers in one firmware: what they cost in flash and RAM against separate builds."""

from __future__ import annotations

import pytest

from avrpid.report import footprint
from avrpid.report.footprint import FootprintRow

ONE_LAYOUT_ALONE = "cascade inner loop (PI) alone"
ONE_LAYOUT_THRICE = "three PIs of one layout"
TWO_LAYOUTS = ("cascade: outer + inner", "slow-integral PI + cascade inner loop")


@pytest.fixture(scope="module")
def rows() -> dict[str, FootprintRow]:
    measured, _ = footprint.footprint_report()
    return {row.firmware: row for row in measured}


def test_controllers_of_one_layout_add_only_their_states(rows: dict[str, FootprintRow]) -> None:
    one, three = rows[ONE_LAYOUT_ALONE], rows[ONE_LAYOUT_THRICE]
    assert (three.controllers, three.layouts) == (3, 1)
    assert three.code == one.code and three.library_data == one.library_data == 0
    assert three.states == 3 * one.states


@pytest.mark.parametrize("name", TWO_LAYOUTS)
def test_a_second_layout_costs_less_than_half_a_build_of_its_own(rows: dict[str, FootprintRow], name: str) -> None:
    """The library is one copy: beside the larger controller's build, the other's layout adds its step,
    its entry points and its facts, less than half of what its own build would hold."""
    row = rows[name]
    assert (row.controllers, row.layouts) == (2, 2)
    other_alone = row.separately - row.largest_alone
    assert row.code - row.largest_alone < other_alone / 2, row
    # Each layout's facts for the shared code are data: a few bytes per layout, no code.
    assert 0 < row.library_data <= 8 * row.layouts
