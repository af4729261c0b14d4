"""Several controllers in one firmware: what they cost in flash and RAM against separate builds."""

from __future__ import annotations

import pytest

from avrpid.report import footprint
from avrpid.report.footprint import FootprintRow

ONE_LAYOUT_ALONE = "cascade inner loop (PI) alone"
ONE_LAYOUT_THRICE = "three PIs of one layout"
#: Two layouts each: with the same integral width (32 bits), and a 48-bit integral beside a 32-bit one.
TWO_LAYOUTS = [("cascade: outer + inner", True), ("slow-integral PI + cascade inner loop", False)]


@pytest.fixture(scope="module")
def rows() -> dict[str, FootprintRow]:
    measured, _ = footprint.footprint_report()
    return {row.firmware: row for row in measured}


def test_controllers_of_one_layout_add_only_their_states(rows: dict[str, FootprintRow]) -> None:
    one, three = rows[ONE_LAYOUT_ALONE], rows[ONE_LAYOUT_THRICE]
    assert (three.controllers, three.layouts) == (3, 1)
    assert three.code == one.code and three.library_data == one.library_data == 0
    assert three.states == 3 * one.states


@pytest.mark.parametrize(("name", "same_integral_width"), TWO_LAYOUTS)
def test_a_second_layout_costs_less_than_a_build_of_its_own(rows: dict[str, FootprintRow], name: str,
                                                             same_integral_width: bool) -> None:
    """The library is one copy: beside the larger controller's build, the other's layout adds its step,
    its entry points and its facts as data, and the shared code grows by taking its layout at run time
    and by the integral width only one of them has. With one integral width that is less than half of
    what the other's own build holds."""
    row = rows[name]
    assert (row.controllers, row.layouts) == (2, 2)
    other_alone = row.separately - row.largest_alone
    added = row.code - row.largest_alone
    assert added < (other_alone / 2 if same_integral_width else other_alone), row
    # Each layout's facts for the shared code are data: a few bytes per layout, no code.
    assert 0 < row.library_data <= 8 * row.layouts
