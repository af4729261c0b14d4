"""Processor-in-the-loop: the real demo firmware in simavr, closing the loop with a simulated plant.

The ELF of firmware/app, built from the scenario's own pid_config.h, runs on a
simulated ATmega328P. Its Timer0 interrupt paces the samples exactly as on
hardware. libsimavr reports two kinds of event (simavr_driver.c): an ADC
conversion starting, answered with the setpoint (ADC0) or the plant's output
(ADC1) in millivolts, and a write to OCR1A, the PWM duty that becomes the
plant's input. Between events the plant advances by the real simulated time.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from avrpid import autotune
from avrpid.gen import header
from avrpid.gen.gains_to_params import PhysicalGains
from avrpid.model import PidParams
from avrpid.sim import simulation as sim
from avrpid.sim.scenario import Scenario
from avrpid.sim.vectors import single_gains
from avrpid.targets import avrbuild, host
from avrpid.targets.avrbuild import Target
from avrpid.targets.paths import BUILD
from avrpid.targets.simavr import CallCycles, SimulationError, driver

AVCC_MILLIVOLTS = 5000
ADC_FULL_SCALE = 1023
SETPOINT_CHANNEL, MEASUREMENT_CHANNEL, INNER_MEASUREMENT_CHANNEL = 0, 1, 2


def millivolts_for(counts: int) -> int:
    """The smallest input that simavr's ADC converts to ``counts`` (it computes mV·1023 // AVCC)."""
    return -(-counts * AVCC_MILLIVOLTS // ADC_FULL_SCALE)


def adc_reading(plant_output: float) -> int:
    return sim.measurement_of(plant_output, (0, ADC_FULL_SCALE))


@dataclass
class PilRun:
    scenario: Scenario
    f_cpu: int
    config_header: Path  # the pid_config.h the firmware was built from; host replays use it too
    times: list[float] = field(default_factory=list)  # each controller sample: when OCR1A was written
    setpoints: list[int] = field(default_factory=list)  # as the firmware read them (ADC0)
    measurements: list[int] = field(default_factory=list)  # as the firmware read them (ADC1)
    outputs: list[int] = field(default_factory=list)  # pid_step's results, as written to OCR1A
    plant_outputs: list[float] = field(default_factory=list)  # y at each measurement
    busy_cycles: list[int] = field(default_factory=list)  # awake cycles in each sample period
    step_cycles: CallCycles = field(default_factory=lambda: CallCycles(0, 0, 0, 0))
    overruns: int = 0  # the firmware's own count of missed samples
    wall_seconds: float = 0.0
    # A cascade's outer loop, one entry per outer sample (the lists above are then the inner loop's).
    outer_times: list[float] = field(default_factory=list)
    outer_setpoints: list[int] = field(default_factory=list)  # ADC0
    outer_measurements: list[int] = field(default_factory=list)  # ADC1
    outer_outputs: list[int] = field(default_factory=list)  # the inner loop's setpoint
    outer_plant_outputs: list[float] = field(default_factory=list)
    # The autotuning demo: its tune's status after each sample, and what it sent on USART0.
    tune_statuses: list[int] = field(default_factory=list)
    uart: str = ""

    @property
    def period_cycles(self) -> int:
        return round(self.scenario.sample_period * self.f_cpu)

    @property
    def cpu_load(self) -> float:
        """The busiest sample period's awake time (ISR, ADC, pid_step, PWM) over the period."""
        return max(self.busy_cycles, default=0) / self.period_cycles

    @property
    def realtime_factor(self) -> float:
        return self.scenario.duration / self.wall_seconds if self.wall_seconds else float("inf")

    def reference_indices(self) -> list[int]:
        """For each PIL sample, the index of the reference loops' sample at the same instant."""
        return [round(moment / self.scenario.sample_period) for moment in self.times]


def demo_gains(scenario: Scenario) -> PhysicalGains:
    """The autotuning demo's pid_gains_t before the tune fills in Kp, Ti, Td and T: the scenario's structure
    and limits, as the floats the firmware holds."""
    config = scenario.derived.config
    structure = config.structure
    low, high = config.input_range or (0, 0)
    return single_gains(PhysicalGains(0.0, 0.0, 0.0, 0.0, structure.setpoint_weight_p, structure.setpoint_weight_d,
                                      structure.filter_ratio or 0.0, structure.tracking_time or 0.0,
                                      config.output_min, config.output_max, config.max_i_term or 0, low, high))


def autotune_defines(scenario: Scenario) -> list[str]:
    """PID_DEMO_AUTOTUNE_INIT, PID_DEMO_AUTOTUNE_RULE and PID_DEMO_GAINS_INIT for the autotuning demo."""
    assert scenario.autotune is not None
    fields = dataclasses.asdict(scenario.autotune.config)
    experiment = ", ".join(f".{name} = {value}{'UL' if name == 'sample_period_us' else ''}"
                           for name, value in fields.items())
    gains = dataclasses.asdict(demo_gains(scenario))
    gains["allow_coarse"] = int(gains["allow_coarse"])
    template = ", ".join(f".{name} = {value.hex()}f" if isinstance(value, float) else f".{name} = {value}"
                         for name, value in gains.items())
    return [f"PID_DEMO_AUTOTUNE_INIT={{{experiment}}}",
            f"PID_DEMO_AUTOTUNE_RULE={autotune.rule_code(scenario.autotune.rule):#x}ULL",
            f"PID_DEMO_GAINS_INIT={{{template}}}"]


def build_firmware(scenario: Scenario) -> tuple[Path, Path]:
    """pid_config.h and the demo ELF for ``scenario`` (the autotuning demo where it has [autotune]), under
    build/pil/<name>/."""
    directory = BUILD / "pil" / scenario.name
    config_header = directory / "pid_config.h"
    header.write_if_changed(config_header, header.render(scenario.controllers, scenario.text), create_directory=True)
    derived = scenario.derived.config
    target = Target(derived.mcu, "-Os", derived.f_cpu)
    if scenario.autotune is not None:
        elf = avrbuild.autotune_demo(config_header, target, directory / "avrpid_autotune_demo.elf",
                                     autotune_defines(scenario))
        return config_header, elf
    return config_header, avrbuild.demo_app(config_header, target, directory / "avrpid_demo.elf")


def run(scenario: Scenario, progress: TextIO | None = sys.stderr) -> PilRun:
    """Run ``scenario`` on the firmware; every sample the firmware takes is recorded."""
    if scenario.derived.config.mcu != "atmega328p":
        raise SimulationError(f"{scenario.name}: the demo app and the PIL target ATmega328P")
    config_header, elf = build_firmware(scenario)
    module = driver()
    ffi, lib = module.ffi, module.lib
    symbols = {name: symbol.address for name, symbol in avrbuild.symbols(elf).items()}
    f_cpu = scenario.derived.config.f_cpu
    avr = lib.avrpid_sim_load(str(elf).encode(), b"atmega328p", f_cpu)
    if avr == ffi.NULL:
        raise SimulationError(f"libsimavr could not load {elf}")
    pil = ffi.new("avrpid_pil_t *")
    # The step whose calls are timed: the controller's, or a cascade's inner loop's.
    _, controllers = header.controllers_of(scenario.controllers)
    timed = next(item.layout_index for item in controllers if item.derived is scenario.derived)
    # The autotuning demo's timed step is the tuner's: what each sample of the experiment costs.
    step_symbol = "pid_autotune_step" if scenario.autotune is not None else f"pid_step_l{timed}"
    lib.avrpid_pil_attach(pil, avr, symbols[step_symbol], AVCC_MILLIVOLTS)
    noise = scenario.noise.generator() if scenario.noise is not None else None
    faults = scenario.faults
    stuck_reading: int | None = None

    def read_int16(name: str) -> int:
        return int.from_bytes(bytes(ffi.buffer(avr.data + symbols[name], 2)), "little", signed=True)

    result = PilRun(scenario, f_cpu, config_header)
    cascade = scenario.outer is not None
    if cascade:
        combined, outer_output = scenario.cascade_plant()
        plant = sim.ContinuousPlant(combined)
    else:
        plant, outer_output = sim.ContinuousPlant(scenario.plant()), []
    end = round(scenario.duration * f_cpu)
    # The load changes are moments the plant's input changes without the firmware doing anything.
    load_changes = sorted(round(moment * f_cpu) for moment, _ in scenario.loads)
    duty = 0
    measured_at: float | None = None
    outer_measured_at: float | None = None
    period_start: tuple[int, int] | None = None
    sampling = False  # between a sample's first conversion and its PWM write
    next_report = 0.1
    started = time.perf_counter()

    while True:
        pending = [cycle for cycle in load_changes if cycle > avr.cycle]
        event = lib.avrpid_pil_run(pil, min([end, *pending]))
        now = avr.cycle / f_cpu
        plant.advance_to(now)
        if event == lib.AVRPID_PIL_STOPPED:
            raise SimulationError(f"{scenario.name}: the firmware stopped at {now:.6f} s")
        open_actuator = faults.actuator_open_at is not None and now >= faults.actuator_open_at
        if event == lib.AVRPID_PIL_UNTIL:
            if avr.cycle >= end:
                break
            plant.set_input(now, (0 if open_actuator else duty) + scenario.load_at(now))
        elif event == lib.AVRPID_PIL_ADC_START:
            if not sampling:  # a sample's first conversion: the period before it ends here
                sampling = True
                if period_start is not None:
                    cycles, asleep = period_start
                    result.busy_cycles.append((avr.cycle - cycles) - (pil.sleeping - asleep))
                period_start = (avr.cycle, pil.sleeping)
            channel = pil.adc_channel
            if channel == SETPOINT_CHANNEL:
                lib.avrpid_pil_set_adc(pil, channel, millivolts_for(scenario.setpoint_at(now)))
            elif cascade and channel == MEASUREMENT_CHANNEL:
                outer_measured_at = sim.output_of(outer_output, plant.state)
                lib.avrpid_pil_set_adc(pil, channel, millivolts_for(adc_reading(outer_measured_at)))
            else:
                measured_at = plant.output
                reading = adc_reading(measured_at + (noise() if noise is not None else 0.0))
                if faults.sensor_stuck_at is not None and now >= faults.sensor_stuck_at:
                    stuck_reading = reading if stuck_reading is None else stuck_reading
                    reading = stuck_reading
                lib.avrpid_pil_set_adc(pil, channel, millivolts_for(reading))
        elif event == lib.AVRPID_PIL_PWM_WRITE:
            duty = pil.pwm_value
            plant.set_input(now, (0 if open_actuator else duty) + scenario.load_at(now))
            sampling = False
            if measured_at is not None:  # the write that follows a measurement is a controller sample
                result.times.append(now)
                result.setpoints.append(read_int16("pid_demo_outer_output" if cascade else "pid_demo_setpoint"))
                result.measurements.append(read_int16("pid_demo_measurement"))
                result.outputs.append(duty)
                result.plant_outputs.append(measured_at)
                if scenario.autotune is not None:
                    result.tune_statuses.append(int(avr.data[symbols["pid_demo_tune_status"]]))
                measured_at = None
            if outer_measured_at is not None:
                result.outer_times.append(now)
                result.outer_setpoints.append(read_int16("pid_demo_setpoint"))
                result.outer_measurements.append(read_int16("pid_demo_outer_measurement"))
                result.outer_outputs.append(read_int16("pid_demo_outer_output"))
                result.outer_plant_outputs.append(outer_measured_at)
                outer_measured_at = None
        if progress is not None and now >= next_report * scenario.duration:
            print(f"pil {scenario.name}: {100 * next_report:3.0f} % ({now:.2f} of {scenario.duration:g} s simulated)",
                  file=progress)
            next_report += 0.1

    result.wall_seconds = time.perf_counter() - started
    cycles = pil.step.cycles
    result.step_cycles = CallCycles(int(cycles.calls), int(cycles.min), int(cycles.max), int(cycles.total))
    result.overruns = read_int16("pid_demo_overruns") & 0xFFFF
    result.uart = bytes(ffi.buffer(pil.uart, pil.uart_length)).decode("ascii", errors="replace")
    return result


@dataclass(frozen=True)
class CrossCheck:
    """pid_step on the host, fed the inputs the firmware read, against the firmware's outputs."""

    host_outputs: list[int]
    first_divergence: int | None  # index of the first differing sample, None if all equal

    def describe(self, run: PilRun) -> str:
        index = self.first_divergence
        if index is None:
            return f"all {len(self.host_outputs)} samples equal"
        return (f"sample {index} at {run.times[index]:.4f} s: setpoint {run.setpoints[index]}, measurement "
                f"{run.measurements[index]}: firmware {run.outputs[index]}, host {self.host_outputs[index]}")


def host_controller(run: PilRun, params: PidParams | None = None, outer: bool = False) -> host.HostPid:
    """pid_step on the host, built against the run's header, with its parameters unless others are given:
    the controller's, or a cascade's inner or ``outer`` one's, by its own layout's functions."""
    scenario = run.scenario
    derived = scenario.outer if outer else scenario.derived
    assert derived is not None
    _, controllers = header.controllers_of(scenario.controllers)
    index = next(item.layout_index for item in controllers if item.derived is derived)
    return host.HostPid(host.build(run.config_header), params or derived.params, index)


def first_divergence(expected: list[int], firmware: list[int]) -> int | None:
    """The index of the first sample where the two differ (or where the shorter ends), None if all equal."""
    divergent = next((index for index, (a, b) in enumerate(zip(expected, firmware)) if a != b), None)
    if divergent is None and len(expected) != len(firmware):
        divergent = min(len(expected), len(firmware))
    return divergent


def _compare(controller: host.HostPid, setpoints: list[int], measurements: list[int],
             firmware: list[int]) -> CrossCheck:
    outputs = controller.steps(setpoints, measurements)
    return CrossCheck(outputs, first_divergence(outputs, firmware))


def cross_check(run: PilRun) -> CrossCheck:
    """The controller's (a cascade's inner loop's) outputs replayed on the host from the inputs it read."""
    return _compare(host_controller(run), run.setpoints, run.measurements, run.outputs)


def cross_check_outer(run: PilRun) -> CrossCheck:
    """A cascade's outer loop replayed on the host from the setpoints and measurements it read."""
    return _compare(host_controller(run, outer=True), run.outer_setpoints, run.outer_measurements,
                    run.outer_outputs)


def _equal_to_host(name: str, checked: CrossCheck, run: PilRun) -> Check:
    return Check(name, 0.0 if checked.first_divergence is None else 1.0, 0.0, checked.first_divergence is None,
                 checked.describe(run))


def timing_checks(run: PilRun) -> list[Check]:
    """No missed sample, and the busiest period's CPU load within its bound."""
    bound = run.scenario.bounds["max_cpu_load"]
    return [Check("missed samples (firmware overrun count)", run.overruns, 0, run.overruns == 0),
            bounded("CPU load of the busiest period", run.cpu_load, min(1.0, bound if bound is not None else 1.0),
                    f"{max(run.busy_cycles, default=0)} of {run.period_cycles} cycles")]


def evaluate_cascade(run: PilRun, inner: CrossCheck, outer: CrossCheck) -> list[Check]:
    """A cascade's checks: both loops equal to the host, sample for sample; no missed sample; the CPU
    load; and the outer loop's step response within the bounds."""
    bounds = run.scenario.bounds
    outer_run = dataclasses.replace(run, times=run.outer_times, setpoints=run.outer_setpoints,
                                    measurements=run.outer_measurements, outputs=run.outer_outputs)
    checks = [_equal_to_host("inner loop outputs = host pid_step", inner, run),
              _equal_to_host("outer loop outputs = host pid_step", outer, outer_run), *timing_checks(run)]
    assert run.scenario.outer is not None
    path = sim.Trajectory(run.scenario.outer.config.gains.sample_period, [float(s) for s in run.outer_setpoints],
                          run.outer_plant_outputs, [float(u) for u in run.outer_outputs])
    return checks + step_checks(path, step_segments(outer_run), bounds, "outer step")


@dataclass(frozen=True)
class References:
    """The same scenario sampled at T: the ideal floating-point loop and the host fixed-point loop."""

    ideal: sim.Trajectory
    fixed_point: sim.Trajectory


def host_loop(run: PilRun, params: PidParams | None = None) -> sim.Trajectory:
    """The run's scenario sampled at T with pid_step on the host, measuring as the 10-bit ADC does."""
    scenario = run.scenario
    return sim.closed_loop(host_controller(run, params).step, scenario.plant(), scenario.sampled(scenario.setpoint_at),
                           scenario.sampled(scenario.load_at), measurement_limits=(0, ADC_FULL_SCALE),
                           idle=_idle(scenario))


def _idle(scenario: Scenario) -> tuple[int, float]:
    # The firmware's first sample comes at its first timer tick, T after reset, with OCR1A at the minimum.
    return 1, float(scenario.derived.config.output_min)


def references(run: PilRun) -> References:
    scenario = run.scenario
    ideal = sim.closed_loop(sim.ideal_controller(scenario.derived).step, scenario.plant(),
                            scenario.sampled(scenario.setpoint_at), scenario.sampled(scenario.load_at),
                            quantise=False, idle=_idle(scenario))
    return References(ideal, host_loop(run))


@dataclass(frozen=True)
class Check:
    name: str
    value: float
    limit: float | None  # None: the scenario states no bound, so nothing is checked
    passed: bool
    detail: str = ""

    @property
    def checked(self) -> bool:
        return self.limit is not None


def bounded(name: str, value: float, limit: float | None, detail: str = "") -> Check:
    """A check of value <= limit; with no limit, a measurement that is shown but not checked."""
    return Check(name, value, limit, limit is None or value <= limit, detail)


def trajectory(run: PilRun) -> sim.Trajectory:
    """The PIL run as a trajectory on the reference loops' sample grid (for metrics and plots)."""
    return sim.Trajectory(run.scenario.sample_period, [float(s) for s in run.setpoints], run.plant_outputs,
                          [float(u) for u in run.outputs])


def step_segments(run: PilRun) -> list[tuple[float, int, int]]:
    """(time, first sample, end sample) of each setpoint step, up to the next setpoint or load change."""
    def first_sample_at(moment: float) -> int:
        return next((index for index, when in enumerate(run.times) if when >= moment), len(run.times))

    changes = sorted(moment for moment, _ in (*run.scenario.setpoints, *run.scenario.loads))
    segments = []
    for moment, _ in run.scenario.setpoints:
        following = [change for change in changes if change > moment]
        start = first_sample_at(moment)
        end = first_sample_at(following[0]) if following else len(run.times)
        if end - start > 1:
            segments.append((moment, start, end))
    return segments


def recovery_time(run: PilRun) -> float | None:
    """Seconds from the last load change until y stays within 2 % of the setpoint (or 1 count).

    None without loads; infinite if y is still outside when the window ends.
    """
    if not run.scenario.loads:
        return None
    moment = run.scenario.loads[-1][0]
    # Until the next setpoint change, which starts a step response of its own.
    until = min([when for when, _ in run.scenario.setpoints if when > moment], default=math.inf)
    after = [(when, y, setpoint) for when, y, setpoint in zip(run.times, run.plant_outputs, run.setpoints)
             if moment <= when < until]
    outside = [when for when, y, setpoint in after if abs(y - setpoint) > max(0.02 * abs(setpoint), 1.0)]
    if outside and outside[-1] == after[-1][0]:
        return math.inf
    return (outside[-1] + run.scenario.sample_period - moment) if outside else 0.0


def deviation(run: PilRun, reference: sim.Trajectory) -> float:
    pairs = [(y, index) for y, index in zip(run.plant_outputs, run.reference_indices())
             if index < len(reference.outputs)]
    return max(abs(y - reference.outputs[index]) for y, index in pairs)


def evaluate(run: PilRun, checked: CrossCheck, refs: References) -> list[Check]:
    bounds = run.scenario.bounds
    from_ideal, from_host = deviation(run, refs.ideal), deviation(run, refs.fixed_point)
    checks = [
        _equal_to_host("firmware outputs = host pid_step", checked, run), *timing_checks(run),
        bounded("max |y PIL − y ideal float|", from_ideal, bounds["max_deviation_from_ideal"]),
        bounded("max |y PIL − y host fixed-point|", from_host, bounds["max_deviation_from_host"]),
    ]
    recovery = recovery_time(run)
    if recovery is not None:
        checks.append(bounded(f"recovery after the load change at {run.scenario.loads[-1][0]:g} s", recovery,
                              bounds["max_recovery_time"]))
    return checks + step_checks(trajectory(run), step_segments(run), bounds, "step")


def step_checks(path: sim.Trajectory, segments: list[tuple[float, int, int]], bounds: dict[str, float | None],
                label: str) -> list[Check]:
    """Overshoot, settling time, steady-state error and IAE of each setpoint step, against the bounds."""
    checks = []
    for moment, start, end in segments:
        metrics = path.metrics(start, end)
        for name, value, bound in (("overshoot", metrics.overshoot, "max_overshoot"),
                                   ("settling time", metrics.settling_time, "max_settling_time"),
                                   ("steady-state error", metrics.steady_state_error, "max_steady_state_error"),
                                   ("IAE", metrics.iae, "max_iae")):
            checks.append(bounded(f"{label} at {moment:g} s: {name}", value, bounds[bound]))
    return checks
