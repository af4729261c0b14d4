"""What a firmware links for the functions it calls, and several controllers in one firmware: what they cost
in flash and RAM against separate builds."""

from __future__ import annotations

import pytest

from avrpid.report import footprint
from avrpid.report.footprint import FloorRow, FootprintRow
from avrpid.targets import avrbuild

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


def test_a_quadcopters_rate_loops_share_one_copy_of_the_code(rows: dict[str, FootprintRow]) -> None:
    """Roll and pitch rate share a layout whatever their gains, so the six loops hold one filtered PID's
    code, not two (the separate builds less one roll-rate PID is still more); the yaw-rate PI and the
    angle loops add their own steps."""
    alone, six = rows["quadcopter roll-rate PID alone"], rows["quadcopter: six loops"]
    assert six.controllers == 6 and six.layouts == 3
    assert six.code < six.separately - alone.code, (six.code, six.separately, alone.code)
    assert footprint.quadcopter_ratio(list(rows.values())) == six.code / alone.code


@pytest.fixture(scope="module")
def floors() -> dict[str, FloorRow]:
    measured, _ = footprint.floor_report()
    return {row.firmware: row for row in measured}


#: Code that only manual mode and gain changes reach, by the prefixes of its symbols.
MODE_CHANGE_CODE = ("pid_step_special", "pid_set_params", "pid_set_manual", "swap_gains", "step_special")


@pytest.mark.parametrize("floor", footprint.FLASH_FLOORS, ids=lambda floor: floor.firmware)
def test_a_firmware_links_only_what_it_calls(floors: dict[str, FloorRow], floor: footprint.FlashFloor) -> None:
    """Functions the firmware never calls are not linked: pid_step reaches the mode-change step only
    through the state, so without pid_set_manual and pid_set_params none of that code is there."""
    linked = {name for name, symbol in avrbuild.symbols(footprint.floor_elf(floor)).items() if symbol.code}
    mode_changes = {name for name in linked if name.startswith(MODE_CHANGE_CODE)}
    if {"set_manual", "set_params"} & set(floor.calls):
        assert any(name.startswith("pid_step_special") for name in mode_changes)
    else:
        assert mode_changes == set()
    assert ("pid_reset_integrator" in linked) == ("reset_integrator" in floor.calls)
    assert floors[floor.firmware].flash > 0


def test_manual_mode_and_gain_changes_add_to_the_floor(floors: dict[str, FloorRow]) -> None:
    first, second = (floors[floor.firmware] for floor in footprint.FLASH_FLOORS[:2])
    assert first.flash < second.flash
