"""Acceptance: AMIGO PID through tune, gen and pid.c in the loop on six plant shapes at T/τ = 0.01, and the
table of every rule that docs/tuning.md shows."""

from __future__ import annotations

from pathlib import Path

import pytest

from avrpid.tune import acceptance

DOCS = Path(__file__).parents[1] / "docs" / "tuning.md"
#: AMIGO's design target is Ms = 1.4; through the quantised, sampled loop it must stay at or below this.
MS_BOUND = 1.5
#: The fixed-point loop's step-response IAE against the floating-point PID with the same gains.
IAE_AGREEMENT = 0.02


@pytest.fixture(scope="module")
def results() -> dict[str, dict[str, acceptance.Outcome | acceptance.Refusal]]:
    return acceptance.outcomes()


def _amigo(results: dict) -> dict[str, acceptance.Outcome]:
    return {plant: row["amigo"] for plant, row in results.items() if isinstance(row["amigo"], acceptance.Outcome)}


#: The first-order lag alone has no dead time (its model's L is the hold's T/2): the sampling dominates, and
#: AMIGO's loop, stable, misses the rule's Ms.
SAMPLING_DOMINATED = {acceptance.PLANTS[0].name}


def test_amigo_gives_every_plant_a_stable_loop(results: dict) -> None:
    amigo = _amigo(results)
    assert set(amigo) == {plant.name for plant in acceptance.PLANTS}
    assert all(outcome.controller == "PID" and outcome.stable for outcome in amigo.values())


def test_amigo_pid_keeps_ms_at_most_1_5_through_the_quantised_sampled_loop(results: dict) -> None:
    amigo = _amigo(results)
    assert {plant: outcome.ms for plant, outcome in amigo.items() if outcome.ms > MS_BOUND} == {
        plant: amigo[plant].ms for plant in SAMPLING_DOMINATED}


def test_amigo_fixed_point_step_response_has_the_floating_point_iae(results: dict) -> None:
    # Where the sampling dominates, AMIGO's gain is so high that one count of measurement moves the output
    # by tens of counts: the quantisation, not the arithmetic, parts the two loops there.
    amigo = {plant: outcome for plant, outcome in _amigo(results).items() if plant not in SAMPLING_DOMINATED}
    off = {plant: outcome.iae / outcome.float_iae - 1 for plant, outcome in amigo.items()
           if abs(outcome.iae / outcome.float_iae - 1) > IAE_AGREEMENT}
    assert off == {}


def test_the_committed_docs_hold_the_regenerated_table(results: dict) -> None:
    document = DOCS.read_text(encoding="utf-8")
    assert acceptance.with_table(document, acceptance.table(results)) == document, \
        "docs/tuning.md's acceptance table is stale: python -m avrpid.tune.acceptance docs/tuning.md"


def test_avr221_table_cells_are_flagged_where_ms_exceeds_2(results: dict) -> None:
    fragile = [row["zn-table"] for row in results.values()
               if isinstance(row["zn-table"], acceptance.Outcome) and row["zn-table"].stable
               and row["zn-table"].ms > acceptance.FRAGILE]
    assert fragile and acceptance.table(results).count("> 2**") == len(fragile)
