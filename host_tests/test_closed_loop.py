"""The generated configuration and pid.c closing the loop on plants discretised exactly at T.

Each case goes the user's way: a TOML configuration -> avrpid's quantised
factors -> pid.c (host build) against the plant, with the measurement
rounded to integer counts as an ADC would. The ideal loop is the same
controller in floating point with the physical gains, seeing the exact plant
output. The bounds are the figures README.md states.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import pytest

from avrpid import batch, config, factors, host, model
from avrpid import simulation as sim
from conftest import HostBuild

STEP = 400.0  # counts: the setpoint step from 0


@dataclass(frozen=True)
class Case:
    name: str
    plant: Callable[[float], sim.LinearPlant]
    configuration: str
    duration: float  # seconds of each simulation
    max_overshoot: float  # fraction of the step
    max_settling_time: float  # seconds to stay within 2 % of the step
    max_steady_state_error: float  # counts
    max_recovery_time: float  # seconds from a saturating load's removal to staying within 2 %
    integral_action: bool = True

    @property
    def derived(self) -> factors.Derived:
        return factors.derive(config.parse(self.configuration, self.name))

    def fresh_plant(self) -> sim.LinearPlant:
        return self.plant(self.derived.config.gains.sample_period)


def _toml(period: float, kp: float, ti: float, td: float, low: int = 0, high: int = 1023) -> str:
    return (f"[pid]\nsample_period = {period}\nkp = {kp}\nti = {ti}\ntd = {td}\n"
            f"[output]\nmin = {low}\nmax = {high}\n")


CASES = [
    Case("first-order lag", lambda t: sim.first_order(1.0, 0.5, t), _toml(0.01, 8.0, 0.05, 0.0),
         duration=5.0, max_overshoot=0.12, max_settling_time=0.6, max_steady_state_error=0.5,
         max_recovery_time=1.0),
    Case("second-order", lambda t: sim.second_order(1.0, 4.0, 0.5, t), _toml(0.05, 4.0, 0.8, 0.1),
         duration=5.0, max_overshoot=0.12, max_settling_time=1.2, max_steady_state_error=0.5,
         max_recovery_time=1.5),
    # No integral action is needed on an integrating plant; the measurement's 1-count resolution
    # leaves up to half a count of error, which no integer controller can see.
    Case("integrator", lambda t: sim.integrator(2.0, t), _toml(0.01, 8.0, 0.0, 0.01, -1023, 1023),
         duration=5.0, max_overshoot=0.01, max_settling_time=0.5, max_steady_state_error=0.5,
         max_recovery_time=math.inf, integral_action=False),
    Case("first-order plus dead time", lambda t: sim.first_order(1.0, 0.5, t, dead_time=0.1),
         _toml(0.05, 3.0, 0.8, 0.05), duration=5.0, max_overshoot=0.05, max_settling_time=1.0,
         max_steady_state_error=0.5, max_recovery_time=3.0),
]
#: Largest |y_fixed − y_float| anywhere on a trajectory: the measurement quantum, one count.
MAX_TRACKING_ERROR = 1.0


def fixed_point(build: HostBuild, parameters: model.PidParams) -> sim.Controller:
    return host.HostPid(build.module, parameters).step


def floating_point(derived: factors.Derived) -> sim.Controller:
    return derived.ideal_controller().step


def samples(case: Case, seconds: float) -> int:
    return round(seconds / case.derived.config.gains.sample_period)


@pytest.mark.parametrize("case", CASES, ids=lambda case: case.name)
def test_step_response_meets_its_bounds(host_build: HostBuild, case: Case) -> None:
    assert case.derived.warnings == ()  # quantisation within 1 %: the bounds assume the designed loop
    trajectory = sim.closed_loop(fixed_point(host_build, case.derived.params), case.fresh_plant(),
                                 [STEP] * samples(case, case.duration))
    metrics = trajectory.metrics()
    assert metrics.overshoot <= case.max_overshoot, metrics
    assert metrics.settling_time <= case.max_settling_time, metrics
    assert metrics.steady_state_error <= case.max_steady_state_error, metrics
    assert min(trajectory.controls) >= case.derived.config.output_min
    assert max(trajectory.controls) <= case.derived.config.output_max


@pytest.mark.parametrize("case", CASES, ids=lambda case: case.name)
def test_tracks_the_floating_point_pid(host_build: HostBuild, case: Case) -> None:
    setpoints = [STEP] * samples(case, case.duration)
    fixed = sim.closed_loop(fixed_point(host_build, case.derived.params), case.fresh_plant(), setpoints)
    ideal = sim.closed_loop(floating_point(case.derived), case.fresh_plant(), setpoints, quantise=False)
    deviation = max(abs(a - b) for a, b in zip(fixed.outputs, ideal.outputs))
    assert deviation <= MAX_TRACKING_ERROR
    assert math.isclose(fixed.metrics().iae, ideal.metrics().iae, rel_tol=0.05)


#: A load that pulls the plant input 2000 counts down, beyond what 0..1023 of output can answer.
SATURATING_LOAD = -2000.0
LOAD_START, LOAD_END, AFTER_LOAD = 1.0, 4.0, 5.0


def windup_trajectory(build: HostBuild, case: Case, parameters: model.PidParams) -> sim.Trajectory:
    count = samples(case, LOAD_END + AFTER_LOAD)
    start, end = samples(case, LOAD_START), samples(case, LOAD_END)
    load = [SATURATING_LOAD if start <= index < end else 0.0 for index in range(count)]
    return sim.closed_loop(fixed_point(build, parameters), case.fresh_plant(), [STEP] * count, load)


@pytest.mark.parametrize("case", [case for case in CASES if case.integral_action], ids=lambda case: case.name)
def test_recovers_from_windup_after_a_saturating_load(host_build: HostBuild, case: Case) -> None:
    removal = samples(case, LOAD_END)
    trajectory = windup_trajectory(host_build, case, case.derived.params)
    assert max(trajectory.controls[removal - samples(case, 1.0):removal]) == case.derived.config.output_max
    assert trajectory.metrics(removal).settling_time <= case.max_recovery_time

    # The same loop with an AVR221-sized integral limit is still off the setpoint at the end:
    # the default limit (one output range) is what makes the recovery above possible.
    unbounded = dataclasses.replace(case.derived.params, max_i_term=model.MAX_I_TERM_LIMIT)
    stuck = windup_trajectory(host_build, case, unbounded)
    assert stuck.metrics(removal).settling_time >= AFTER_LOAD - case.derived.config.gains.sample_period


def test_plant_discretisation_is_exact() -> None:
    # A first-order lag under a held unit input: y(nT) = K(1 − e^(−nT/τ)) exactly, for any T.
    for period in (0.001, 0.1, 1.0):
        plant = sim.first_order(3.0, 0.7, period)
        for step in range(1, 50):
            plant.step(1.0)
            assert math.isclose(plant.output, 3.0 * (1 - math.exp(-step * period / 0.7)), rel_tol=1e-9)
    # An undamped second-order system under a unit input: y(t) = K(1 − cos ωt).
    oscillator = sim.second_order(1.0, 2.0, 0.0, 0.05)
    for step in range(1, 200):
        oscillator.step(1.0)
        assert math.isclose(oscillator.output, 1 - math.cos(2.0 * step * 0.05), abs_tol=1e-9)
    # Dead time delays the input by whole samples.
    delayed = sim.first_order(1.0, 1.0, 0.1, dead_time=0.3)
    assert [delayed.step(1.0) for _ in range(3)] == [0.0, 0.0, 0.0] and delayed.step(1.0) > 0


@pytest.mark.parametrize("case", CASES, ids=lambda case: case.name)
def test_batch_simulation_in_c_equals_the_python_loop(host_build: HostBuild, case: Case) -> None:
    count = samples(case, LOAD_END + AFTER_LOAD)
    load = [SATURATING_LOAD if samples(case, LOAD_START) <= index < samples(case, LOAD_END) else 0.0
            for index in range(count)]
    expected = sim.closed_loop(fixed_point(host_build, case.derived.params), case.fresh_plant(),
                               [STEP] * count, load)
    simulated = batch.run(batch.build(), case.derived.params, case.fresh_plant(), [round(STEP)] * count, load)
    assert simulated.outputs == expected.outputs  # bit for bit: same arithmetic in the same order
    assert simulated.controls == expected.controls


@pytest.mark.parametrize("case", CASES, ids=lambda case: case.name)
def test_continuous_plant_agrees_with_the_sampled_one(case: Case) -> None:
    # Inputs changing on the sample grid: advancing by elapsed time must give the ZOH samples.
    sampled, continuous = case.fresh_plant(), sim.ContinuousPlant(case.fresh_plant())
    period = case.derived.config.gains.sample_period
    for index in range(200):
        plant_input = 300.0 * math.sin(index / 7.0)
        continuous.advance_to(index * period)
        assert math.isclose(continuous.output, sampled.output, rel_tol=1e-9, abs_tol=1e-9)
        continuous.set_input(index * period, plant_input)
        sampled.step(plant_input)
