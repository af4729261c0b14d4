"""The autotuning demo in the loop: what its run is checked against.

A scenario with [autotune] runs firmware/autotune_demo in simavr (avrpid.sim.pil.run). Its run is
compared with:
- the Python model of the tuner (avrpid.autotune) and the host build of pid_autotune.c, fed the
  measurements the firmware read, then the controller with the tuned gains: sample for sample;
- the report line the firmware sent on USART0, against the model's;
- the exact limit cycle of the sampled loop: the same relay (its final bias) on the same plant sampled at
  T, without quantisation or noise, run until periodic;
- ``avrpid identify --kind relay`` on the recorded trace;
- the margins of the tuned loop, against the rule's gains from the exact limit cycle.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from avrpid import autotune
from avrpid.gen import config as configuration
from avrpid.gen import factors, gains_to_params
from avrpid.model import Pid, PidParams
from avrpid.sim.pil import Check, CrossCheck, PilRun, bounded, demo_gains, first_divergence, timing_checks
from avrpid.sim.scenario import Scenario
from avrpid.targets import host
from avrpid.tune import analysis, identify
from avrpid.tune import loop as loops

#: The limit cycle's cycles simulated, and the last ones averaged.
LIMIT_CYCLE_CYCLES, LIMIT_CYCLE_AVERAGED = 80, 20
#: What a tune is held to (docs/autotune.md states them).
LIMIT_CYCLE_TOLERANCE = 0.02  # measured amplitude and period against the exact limit cycle
IDENTIFY_TOLERANCE = 0.05  # Ku and Pu against avrpid identify --kind relay on the same trace
MS_TOLERANCE = 0.1  # the tuned loop's Ms against the rule's Ms from the exact limit cycle


@dataclass(frozen=True)
class Replay:
    """The demo's logic run off the firmware, from the measurements it read."""

    outputs: list[int]
    statuses: list[int]  # after each sample
    tuner: autotune.Tuner
    params: PidParams | None  # the tuned parameters, where the tune finished and the device takes them


class Tuner(Protocol):
    """What the demo asks of a tuner: avrpid.autotune.Tuner, or host.HostTuner."""

    @property
    def status(self) -> int: ...

    def step(self, measurement: int) -> int: ...

    def gains(self, rule: str) -> tuple[float, float, float, float] | None: ...


class Controller(Protocol):
    """What the demo asks of a controller: avrpid.model.Pid, or host.HostPid."""

    def step(self, setpoint: int, measurement: int) -> int: ...

    def set_manual(self, output: int) -> None: ...

    def set_automatic(self) -> None: ...

    def set_params(self, params: PidParams) -> int: ...


def tuned_gains(scenario: Scenario, tuner: Tuner) -> gains_to_params.PhysicalGains | None:
    """The pid_gains_t the demo hands to pid_params_from_gains(), or None unless the tune is done."""
    assert scenario.autotune is not None
    found = tuner.gains(scenario.autotune.rule)
    if found is None:
        return None
    kp, ti, td, period = found
    return dataclasses.replace(demo_gains(scenario), kp=kp, ti=ti, td=td, sample_period=period)


def _hand_over(scenario: Scenario, tuner: Tuner, controller: Controller) -> PidParams | None:
    """The demo's hand_over(): the tuned parameters, taken by the controller, or None where the device
    would refuse them."""
    gains = tuned_gains(scenario, tuner)
    if gains is None:
        return None
    try:
        params = gains_to_params.params_from_gains(gains, scenario.derived.layout)
    except gains_to_params.GainsError:
        return None
    if controller.set_params(params) != 0:
        return None
    controller.set_automatic()
    return params


def _demo(run: PilRun, tuner: Tuner, controller: Controller) -> tuple[list[int], list[int], PidParams | None]:
    """autotune_demo/main.c's control_sample() on the readings the firmware took: the tuner drives the output
    with the controller following it in manual mode; a finished tune's gains become the controller's at the
    next sample, still a manual one; then the tuned controller runs, or else the output is the safe one."""
    scenario = run.scenario
    assert scenario.autotune is not None
    outputs, statuses = [], []
    tuning = tuner.status == autotune.RUNNING
    hand_over_due, params = False, None
    for setpoint, measurement in zip(run.setpoints, run.measurements):
        if tuning:
            output = tuner.step(measurement)
            controller.set_manual(output)
            controller.step(setpoint, measurement)
            tuning = tuner.status == autotune.RUNNING
            hand_over_due = tuner.status == autotune.DONE
        elif hand_over_due:
            output = controller.step(setpoint, measurement)
            hand_over_due = False
            params = _hand_over(scenario, tuner, controller)
        elif params is not None:
            output = controller.step(setpoint, measurement)
        else:
            output = scenario.autotune.config.safe_output
        outputs.append(output)
        statuses.append(tuner.status)
    return outputs, statuses, params


def replay(run: PilRun) -> Replay:
    """The demo on the model: avrpid.autotune's tuner, then avrpid.model's controller."""
    scenario = run.scenario
    assert scenario.autotune is not None
    tuner = autotune.Tuner.start(scenario.autotune.config, run.measurements[0])
    outputs, statuses, params = _demo(run, tuner, Pid(scenario.derived.layout, scenario.derived.params))
    return Replay(outputs, statuses, tuner, params)


def host_outputs(run: PilRun) -> list[int]:
    """The demo on the host: pid_autotune.c and pid.c compiled by cffi."""
    scenario = run.scenario
    assert scenario.autotune is not None
    tuner = host.HostTuner(host.build_autotune(run.config_header), scenario.autotune.config, run.measurements[0])
    return _demo(run, tuner, host.HostPid(host.build(run.config_header), scenario.derived.params))[0]


def cross_check(run: PilRun) -> CrossCheck:
    """The run replayed on the host (pid_autotune.c, then pid.c with the tuned parameters)."""
    outputs = host_outputs(run)
    return CrossCheck(outputs, first_divergence(outputs, run.outputs))


def ended_at(run: PilRun) -> int:
    """The sample at which the tune ended (finished or aborted)."""
    return next(index for index, status in enumerate(run.tune_statuses) if status != autotune.RUNNING)


@dataclass(frozen=True)
class LimitCycle:
    period: float  # samples, the mean of the last cycles
    amplitude: float  # half the sampled measurement's peak to peak, counts


#: A reading rounds the plant's output, so an integer reading beyond setpoint ± H is a continuous output
#: beyond setpoint ± (H + ½): the relay's thresholds on the exact loop.
READING_THRESHOLD = 0.5


def limit_cycle(scenario: Scenario, bias: int) -> LimitCycle:
    """The relay's limit cycle on the sampled plant, exactly: no quantisation, no noise, bias held, and the
    relay's switching thresholds as its integer readings place them on the continuous output."""
    assert scenario.autotune is not None
    tune = scenario.autotune.config
    sign = -1.0 if tune.options & autotune.REVERSE else 1.0
    plant = scenario.plant()
    plant.reset()
    high, rises, values = True, [], []
    setpoint = sign * tune.setpoint
    index = 0
    while len(rises) <= LIMIT_CYCLE_CYCLES and index < 2_000_000:
        directed = sign * plant.output
        values.append(directed)
        if high and directed >= setpoint + tune.hysteresis + READING_THRESHOLD:
            high = False
        elif not high and directed < setpoint - tune.hysteresis - READING_THRESHOLD:
            high = True
            rises.append(index)
        plant.step((bias + tune.amplitude if high else bias - tune.amplitude) + scenario.load_at(0.0))
        index += 1
    if len(rises) <= LIMIT_CYCLE_AVERAGED:
        raise ValueError(f"{scenario.name}: the relay gives no limit cycle on this plant")
    last = rises[-LIMIT_CYCLE_AVERAGED - 1:]
    swings = [max(values[a:b]) - min(values[a:b]) for a, b in itertools.pairwise(last)]
    return LimitCycle((last[-1] - last[0]) / LIMIT_CYCLE_AVERAGED, float(np.mean(swings)) / 2)


def relay_record(run: PilRun, bias: int) -> identify.Record:
    """The trace of the tune's steady relay: its last samples at the levels bias ± d, up to its end."""
    assert run.scenario.autotune is not None
    amplitude = run.scenario.autotune.config.amplitude
    end = ended_at(run)
    start = end
    while start > 0 and run.outputs[start - 1] in (bias - amplitude, bias + amplitude):
        start -= 1
    return identify.Record(np.array(run.times[start:end]), np.array(run.outputs[start:end], dtype=float),
                           np.array(run.measurements[start:end], dtype=float))


def margins_of(scenario: Scenario, kp: float, ti: float, td: float) -> loops.Margins:
    """avrpid margins for the scenario's structure with these gains, on its plant: the quantised loop."""
    base = scenario.derived.config
    gains = configuration.Gains(base.gains.sample_period, kp, kp / ti if ti else 0.0, kp * td, ti, td)
    derived = factors.derive(dataclasses.replace(base, gains=gains), allow_coarse=True)
    return loops.margins(analysis.quantised_loop(derived, scenario.plant_model))


def rule_gains(rule: str, ultimate_gain: float, ultimate_period: float) -> tuple[float, float, float]:
    kp_ratio, ti_ratio, td_ratio = autotune.RULES[rule]
    return (float(kp_ratio) * ultimate_gain, float(ti_ratio) * ultimate_period, float(td_ratio) * ultimate_period)


def relative(value: float, reference: float) -> float:
    return abs(value - reference) / abs(reference)


def evaluate(run: PilRun, host_check: CrossCheck) -> list[Check]:
    """The checks of an autotuning run (see the module's docstring), with its replay on the host
    (cross_check())."""
    scenario = run.scenario
    assert scenario.autotune is not None
    tune, rule = scenario.autotune.config, scenario.autotune.rule
    model = replay(run)
    checks = [_equal("firmware outputs = model (autotune, then the tuned PID)", model.outputs, run.outputs, run),
              _equal("firmware outputs = host pid_autotune.c and pid.c", host_check.host_outputs, run.outputs, run),
              _equal("tune status = model's, sample for sample", model.statuses, run.tune_statuses, run),
              Check("report line on USART0 = model's", 0.0, 0.0, run.uart == model.tuner.report() + "\n",
                    run.uart.strip()),
              *timing_checks(run)]
    result = model.tuner.result()
    if result is None:
        return checks
    exact = limit_cycle(scenario, model.tuner.bias)
    period_samples = float(result.ultimate_period_samples)
    checks += [
        bounded("period against the exact limit cycle (relative)", relative(period_samples, exact.period),
                LIMIT_CYCLE_TOLERANCE, f"{period_samples:.3f} against {exact.period:.3f} samples"),
        bounded("amplitude against the exact limit cycle (relative)",
                relative(float(result.amplitude), exact.amplitude), LIMIT_CYCLE_TOLERANCE,
                f"{float(result.amplitude):.3f} against {exact.amplitude:.3f} counts")]
    host_relay = identify.relay(relay_record(run, model.tuner.bias), None, float(tune.hysteresis))
    ku, pu = float(result.ultimate_gain), period_samples * scenario.sample_period
    checks += [
        bounded("Ku against avrpid identify --kind relay (relative)", relative(ku, host_relay.ultimate_gain),
                IDENTIFY_TOLERANCE, f"{ku:.5g} against {host_relay.ultimate_gain:.5g}"),
        bounded("Pu against avrpid identify --kind relay (relative)", relative(pu, host_relay.ultimate_period),
                IDENTIFY_TOLERANCE, f"{pu:.5g} s against {host_relay.ultimate_period:.5g} s")]
    gains = tuned_gains(scenario, model.tuner)
    assert gains is not None
    tuned = margins_of(scenario, gains.kp, gains.ti, gains.td)
    exact_ku = 4 * tune.amplitude / (math.pi * math.sqrt(exact.amplitude**2 - tune.hysteresis**2))
    expected = margins_of(scenario, *rule_gains(rule, exact_ku, exact.period * scenario.sample_period))
    checks.append(bounded(f"Ms of the tuned loop against {rule}'s from the exact limit cycle",
                          abs(tuned.ms - expected.ms), MS_TOLERANCE, f"Ms {tuned.ms:.3f} against {expected.ms:.3f}"))
    return checks


def _equal(name: str, expected: list[int], firmware: list[int], run: PilRun) -> Check:
    divergent = first_divergence(expected, firmware)
    detail = (f"all {len(firmware)} samples equal" if divergent is None else
              f"sample {divergent} at {run.times[divergent]:.4f} s: firmware {firmware[divergent]}, "
              f"expected {expected[divergent]}")
    return Check(name, 0.0 if divergent is None else 1.0, 0.0, divergent is None, detail)
