"""AMIGO and migo on the benchmark plants at T/τ = 0.01: the loops they make, through tune and gen, with
the header's quantised factors on the sampled loop."""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import pytest

from avrpid.gen.config import ConfigError
from avrpid.sim import plants
from avrpid.tune import acceptance, analysis, design, loop

SAMPLE_PERIOD = 0.01
DESIGN_MS = 1.4
#: AMIGO's bound on the lag benchmarks; migo's agreement with its own bound.
AMIGO_MS_BOUND = 1.5
MIGO_MS_AGREEMENT = 0.02
CONTROLLERS = ("PI", "PID")


def _lags(count: int) -> str:
    # (s + 1)^n expanded by the binomial theorem: the coefficients C(n, k), highest power first.
    return f'type = "transfer_function"\nnum = [1.0]\nden = {[float(math.comb(count, k)) for k in range(count + 1)]}'


LAG_BENCHMARKS = {f"{count} equal lags 1/(s + 1)^{count}": _lags(count) for count in (2, 4, 8)}
UNDERDAMPED = {f"underdamped ζ = {zeta}": f'type = "transfer_function"\nnum = [1.0]\nden = [1.0, {2 * zeta}, 1.0]'
               for zeta in (0.2, 0.5)}
PLANTS = {**LAG_BENCHMARKS, **UNDERDAMPED, **{case.name: case.table for case in acceptance.PLANTS}}
#: AMIGO's FOPDT of a lightly damped plant misses its resonance: the PID it gives is unstable there, and
#: the warning names migo.
AMIGO_UNSTABLE = {("underdamped ζ = 0.2", "PID")}


@dataclass(frozen=True)
class Tuned:
    gains: design.rules.Gains | None
    margins: loop.Margins | None
    warnings: tuple[str, ...] = ()
    refusal: str = ""

    @property
    def integral_gain(self) -> float:
        assert self.gains is not None and self.gains.ti is not None
        return self.gains.kp / self.gains.ti


def _tune(name: str, rule: str, controller: str) -> Tuned:
    text = f"[plant]\n{PLANTS[name]}\n"
    plant = plants.parse(text)
    request = design.Request(rule, controller, SAMPLE_PERIOD)
    try:
        gains = design.gains_for(plant, request)
    except ConfigError as refusal:
        return Tuned(None, None, refusal=str(refusal))
    derived = design.derive(design.configuration(gains, plant, name, text, request, acceptance.BASE), name)
    result = analysis.analyse(derived, plant, 100.0, 100.0, duration=1.0)
    return Tuned(gains, result.margins, tuple(analysis.warnings(result, rule, request.design_ms)))


@pytest.fixture(scope="module")
def tuned() -> dict[tuple[str, str, str], Tuned]:
    return {(name, rule, controller): _tune(name, rule, controller)
            for name in PLANTS for rule in ("amigo", "migo") for controller in CONTROLLERS}


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("name", LAG_BENCHMARKS)
def test_amigo_keeps_ms_at_most_1_5_on_the_lag_benchmarks(tuned: dict, name: str, controller: str) -> None:
    outcome = tuned[name, "amigo", controller]
    assert outcome.margins is not None and outcome.margins.stable
    assert outcome.margins.ms <= AMIGO_MS_BOUND


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("name", PLANTS)
def test_amigo_gives_every_plant_a_loop_with_its_ms_reported(tuned: dict, name: str, controller: str) -> None:
    outcome = tuned[name, "amigo", controller]
    assert outcome.margins is not None and math.isfinite(outcome.margins.ms) and outcome.margins.ms > 1.0
    assert outcome.margins.stable == ((name, controller) not in AMIGO_UNSTABLE)
    missed = not outcome.margins.stable or abs(outcome.margins.ms - DESIGN_MS) > 0.1
    named = [warning for warning in outcome.warnings if "--rule migo --ms 1.4" in warning]
    assert bool(named) == missed


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("name", PLANTS)
def test_migo_meets_its_ms_on_every_plant(tuned: dict, name: str, controller: str) -> None:
    outcome = tuned[name, "migo", controller]
    assert outcome.margins is not None and outcome.margins.stable
    assert abs(outcome.margins.ms - DESIGN_MS) <= MIGO_MS_AGREEMENT
    assert outcome.warnings == ()
    assert outcome.gains is not None and (outcome.gains.n is not None) == (controller == "PID")


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("name", PLANTS)
def test_migo_integral_gain_is_at_least_amigos_where_amigo_meets_the_bound(tuned: dict, name: str,
                                                                           controller: str) -> None:
    amigo, migo = tuned[name, "amigo", controller], tuned[name, "migo", controller]
    if amigo.margins is None or not amigo.margins.stable or amigo.margins.ms > DESIGN_MS:
        pytest.skip(f"AMIGO does not meet Ms <= {DESIGN_MS} here")
    assert migo.integral_gain >= amigo.integral_gain * (1 - 1e-6)


def test_migo_ms_is_python_controls_on_a_reference_loop(tuned: dict) -> None:
    """The loop rebuilt from python-control's own ZOH discretisation, feedback and frequency response."""
    gains = tuned["4 equal lags 1/(s + 1)^4", "migo", "PI"].gains
    assert gains is not None and gains.ti is not None
    plant = control.sample_system(control.tf([1.0], [1.0, 4.0, 6.0, 4.0, 1.0]), SAMPLE_PERIOD, method="zoh")
    z = control.tf([1.0, 0.0], [1.0], SAMPLE_PERIOD)
    controller = gains.kp + gains.kp / gains.ti * SAMPLE_PERIOD * z / (z - 1)
    sensitivity = control.feedback(1, controller * plant)
    omega = np.logspace(-3, math.log10(math.pi / SAMPLE_PERIOD), 20000)
    magnitude = np.abs(sensitivity(np.exp(1j * omega * SAMPLE_PERIOD)))
    assert magnitude.max() == pytest.approx(DESIGN_MS, abs=MIGO_MS_AGREEMENT)
    assert all(abs(pole) < 1 for pole in sensitivity.poles())
