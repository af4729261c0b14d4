"""How closely the fixed-point loop follows the floating-point PID with the same physical gains, at sample
periods from 10^-4 to 10^-1 of the plant's time constant.

Each case is a plant with fixed physical gains, a sample period and an output range. The fixed-point
loop is pid.c in the batch simulator, with the factors the generator chooses; the reference is the
floating-point PID, fed the same quantised measurements and driving the same whole-count output
(rounded half up, as the firmware's), so that what differs is the arithmetic, not the actuator. Both
are also run with the scaling avrpid 0.1 chose (the assembly kernel's byte shifts and a 32-bit
integral, 10 significant bits): the table's "was" figures. Everything here is deterministic, so the
table is regenerated, not typed.
"""

from __future__ import annotations

import functools
import math
import textwrap
from collections.abc import Callable
from dataclasses import dataclass, replace

from avrpid import model
from avrpid.gen import config, factors, header
from avrpid.sim import batch, plants
from avrpid.sim import simulation as sim
from avrpid.targets.paths import BUILD

#: The bound: relative difference of the integrated absolute error.
TOLERANCE = 0.01
#: T/τ: the plants' time constants are 1 s.
PERIODS = (1e-4, 1e-3, 1e-2, 1e-1)
#: Output range and the setpoint step in it.
RANGES = ((0, 1023, 400), (-32767, 32767, 10000))
DURATION = 10.0  # seconds, ten time constants


@dataclass(frozen=True)
class PlantCase:
    name: str
    plant: str  # a [plant] table in the plant-file format
    gains: str  # the [pid] keys besides sample_period

    def sampled(self, period: float) -> sim.LinearPlant:
        return plants.parse(f"[plant]\n{self.plant}\n").sampled(period)


PLANTS = (
    PlantCase("first-order", 'type = "fopdt"\ngain = 1.0\ntime_constant = 1.0\ndead_time = 0.0',
              "kp = 2.0\nti = 1.0"),
    PlantCase("third-order lag", 'type = "transfer_function"\nnum = [1.0]\nden = [1.0, 3.0, 3.0, 1.0]',
              "kp = 1.5\nti = 2.5\ntd = 0.6\nn = 10.0"),
    PlantCase("dead time", 'type = "fopdt"\ngain = 1.0\ntime_constant = 1.0\ndead_time = 0.2',
              "kp = 2.4\nti = 0.6\ntd = 0.1\nn = 10.0"),
    PlantCase("integrating", 'type = "integrating"\ngain = 1.0\ntime_constant = 1.0\ndead_time = 0.0',
              "kp = 0.4\nti = 8.0\ntd = 1.0\nn = 10.0"),
)


@dataclass(frozen=True)
class Result:
    plant: str
    period: float
    output_range: tuple[int, int]
    fixed_iae: float
    ideal_iae: float
    worst_bits: int  # the fewest significant bits of a factor (16 for exact ones)

    @property
    def deviation(self) -> float:
        return self.fixed_iae / self.ideal_iae - 1


def configuration(case: PlantCase, period: float, low: int, high: int) -> str:
    return f"[pid]\nsample_period = {period!r}\n{case.gains}\n[output]\nmin = {low}\nmax = {high}\n"


@functools.cache
def _ideal_iae(case: PlantCase, period: float, low: int, high: int, step: int) -> float:
    derived = factors.derive(config.parse(configuration(case, period, low, high), case.name))
    ideal = sim.ideal_controller(derived)
    count = round(DURATION / period)
    return sim.closed_loop(lambda setpoint, measurement: math.floor(ideal.step(setpoint, measurement) + 0.5),
                           case.sampled(period), [float(step)] * count, quantise=True).metrics().iae


@functools.cache
def run(case: PlantCase, period: float, output: tuple[int, int, int], before: bool = False) -> Result:
    """The case's IAE in fixed point (with avrpid 0.1's scaling if ``before``) and in floating point."""
    low, high, step = output
    text = configuration(case, period, low, high)
    derived = factors.derive(config.parse(text, case.name), allow_coarse=before, kernel_only=before,
                             min_bits=10 if before else factors.MIN_SIGNIFICANT_BITS)
    slug = f"{case.name.replace(' ', '_')}_{period:g}_{low}_{high}{'_before' if before else ''}"
    config_header = BUILD / "accuracy" / slug / "pid_config.h"
    header.write_if_changed(config_header, header.render(derived, text), create_directory=True)
    count = round(DURATION / period)
    fixed = batch.run(batch.build(config_header), derived.params, case.sampled(period), [step] * count)
    worst = min(16 if factor.value == factor.exact else factor.value.bit_length()
                for factor in derived.factors[:3] if factor.physical)
    return Result(case.name, period, (low, high), fixed.metrics().iae, _ideal_iae(case, period, low, high, step),
                  worst)


#: Changes of gains on the running loop: the old gains are the case's with Kp and Ti times these, so the
#: change to the case's own gains is Kp ×10, Kp ×0.1 and Ti ×100.
RETUNES = {"Kp x10": (0.1, 1.0), "Kp x0.1": (10.0, 1.0), "Ti x100": (1.0, 0.01)}


@dataclass(frozen=True)
class RetuneResult:
    plant: str
    period: float
    output_range: tuple[int, int]
    change: str
    fixed_iae: float  # from the change on
    ideal_iae: float

    @property
    def deviation(self) -> float:
        return self.fixed_iae / self.ideal_iae - 1


def _scaled_gains(gains: str, kp_factor: float, ti_factor: float) -> str:
    lines = []
    for line in gains.splitlines():
        key, value = (part.strip() for part in line.split("="))
        factor = {"kp": kp_factor, "ti": ti_factor}.get(key, 1.0)
        lines.append(f"{key} = {float(value) * factor!r}")
    return "\n".join(lines)


@functools.cache
def retune(case: PlantCase, period: float, output: tuple[int, int, int], change: str) -> RetuneResult | None:
    """The loop with the old gains of ``change`` until halfway, when the setpoint steps to half and the case's
    own gains take over through pid_set_params(): the IAE from the change on, in fixed point (run-time scaling,
    the scaling changing with the gains) and in floating point from the same state.

    The reference replays the fixed-point loop's outputs up to and including the step of the change (which
    outputs the old gains' value), so that the plant is in the same state; the floating-point PID with the new
    gains then starts from the model's integral, filter state and inputs at that step. None where no int16
    factor holds the old gains (Kp ×10 with Kd/T already beyond 3276 per count)."""
    low, high, step = output
    old_case = PlantCase(case.name, case.plant, _scaled_gains(case.gains, *RETUNES[change]))
    texts = [configuration(item, period, low, high).replace("[output]", 'scaling = "run-time"\n[output]')
             for item in (old_case, case)]
    configs = [config.parse(text, case.name) for text in texts]
    features = factors.Layout(**factors._structure(configs[1]), wide_integral=True, fixed_scaling=False).features
    try:
        old, new = (factors.derive_run_time(item, features) for item in configs)
    except config.ConfigError:
        return None
    slug = f"retune_{case.name.replace(' ', '_')}_{period:g}_{low}_{high}"
    config_header = BUILD / "accuracy" / slug / "pid_config.h"
    header.write_if_changed(config_header, header.render([new], texts[1]), create_directory=True)
    count = round(DURATION / period)
    at = count // 2
    setpoints = [step] * at + [step // 2] * (count - at)
    fixed = batch.run(batch.build(config_header), old.params, case.sampled(period), setpoints,
                      change=(at, new.params))
    # The model through the step of the change, on the fixed loop's measurements: its state there.
    state = model.Pid(new.layout, old.params)
    for index in range(at + 1):
        if index == at:
            state.set_params(new.params)
        measured = sim.measurement_of(fixed.outputs[index])
        if state.step(setpoints[index], measured) != fixed.controls[index]:
            raise AssertionError(f"{slug}: the batch loop and the model differ at sample {index}")
    scaling = state.scaling
    controller = replace(sim.ideal_controller(new), integral=state.integral / 2.0**scaling.integral_shift,
                         derivative=state.derivative / 2.0**(scaling.sum_shift + model.FILTER_FRACTION_BITS),
                         last=(float(setpoints[at]), float(sim.measurement_of(fixed.outputs[at]))),
                         saturation=state.saturation)
    samples = 0

    def reference(setpoint: int, measurement: int) -> float:
        nonlocal samples
        samples += 1
        if samples <= at + 1:
            return fixed.controls[samples - 1]
        return math.floor(controller.step(setpoint, measurement) + 0.5)

    ideal = sim.closed_loop(reference, case.sampled(period), [float(value) for value in setpoints], quantise=True)
    return RetuneResult(case.name, period, (low, high), change, fixed.metrics(at).iae, ideal.metrics(at).iae)


def cases() -> list[tuple[PlantCase, float, tuple[int, int, int]]]:
    return [(case, period, output) for case in PLANTS for period in PERIODS for output in RANGES]


def _before(case: PlantCase, period: float, output: tuple[int, int, int]) -> Result | None:
    try:
        return run(case, period, output, before=True)
    except config.ConfigError:
        return None


def table(progress: Callable[[str], None] | None = None) -> str:
    """The markdown table: each case's IAE difference now and with avrpid 0.1's scaling."""
    lines = ["| plant | output | " + " | ".join(f"T/τ = {period:g}" for period in PERIODS) + " |",
             "| --- | --- |" + " --- |" * len(PERIODS)]
    for case in PLANTS:
        for output in RANGES:
            cells = []
            for period in PERIODS:
                if progress:
                    progress(f"accuracy: {case.name}, T = {period:g} s, output {output[0]}..{output[1]}")
                then = _before(case, period, output)
                was = "refused" if then is None else f"{100 * then.deviation:+.2f} %"
                cells.append(f"{100 * run(case, period, output).deviation:+.2f} % (was {was})")
            lines.append(f"| {case.name} | {output[0]}..{output[1]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary() -> str:
    """One sentence for the README: the worst difference now and with avrpid 0.1's scaling."""
    now = max(abs(run(*item).deviation) for item in cases())
    before = [_before(*item) for item in cases()]
    refused = sum(result is None for result in before)
    worst_before = max(abs(result.deviation) for result in before if result is not None)
    return (f"Over {len(cases())} closed loops at T/τ from {PERIODS[0]:g} to {PERIODS[-1]:g}, the fixed-point "
            f"loop's IAE stays within {100 * now:.2f} % of the floating-point PID's (bound {100 * TOLERANCE:g} %); "
            f"avrpid 0.1's scaling missed it by up to {100 * worst_before:.1f} % and refused {refused} of the "
            "gains ([how it is measured](docs/accuracy.md)).")


def retune_cases() -> list[tuple[PlantCase, float, tuple[int, int, int], str]]:
    return [(*item, change) for item in cases() for change in RETUNES]


def retune_paragraph() -> str:
    results = [retune(*item) for item in retune_cases()]
    held = [result for result in results if result is not None]
    worst = max(held, key=lambda result: abs(result.deviation))
    return textwrap.fill(
        f"**Gains changed on the running loop.** Each loop also runs with other gains for the first half "
        f"({', '.join(RETUNES)}: the old gains are the case's with Kp or Ti scaled the other way), and then "
        f"takes the case's own through `pid_set_params()` at a setpoint step to half, the scaling changing "
        f"with the gains (`scaling = \"run-time\"`). The reference replays the fixed-point loop up to the "
        f"step of the change and then runs the floating-point PID with the new gains from the model's state "
        f"there. Over the {len(held)} changes, the IAE from the change on stays within "
        f"{100 * abs(worst.deviation):.2f} % of the reference (bound {100 * TOLERANCE:g} %; the worst: "
        f"{worst.plant}, T/τ = {worst.period:g}, {worst.change}); in {len(results) - len(held)} more, no int16 "
        f"factor holds the old gains.", width=104, break_on_hyphens=False)


def page(progress: Callable[[str], None] | None = None) -> str:
    """docs/accuracy.md."""
    plant_lines = "\n".join(f"- **{case.name}:** `{case.plant.replace(chr(10), ', ')}`; gains "
                             f"`{case.gains.replace(chr(10), ', ')}`" for case in PLANTS)
    return f"""# Accuracy at any sample time

<!-- Generated by avrpid.report.accuracy (invoke docs); do not edit. -->

Each loop below has fixed physical gains and is sampled at T/τ from {PERIODS[0]:g} to {PERIODS[-1]:g}
(the plants' time constants are 1 s), so Ti spans up to tens of thousands of samples. The
fixed-point loop is `pid.c` with the factors `avrpid gen` chooses, run in the batch simulator for
{DURATION:g} s after a setpoint step ({RANGES[0][2]} counts in 0..{RANGES[0][1]}, {RANGES[1][2]} in
±{RANGES[1][1]}). The reference is the floating-point PID with the same gains, fed the same quantised
measurements and driving the same whole-count output: an integer actuator alone moves the IAE of
a small step by about 1.4 %, which is the actuator's resolution, not the controller's arithmetic.

Each cell is the fixed-point IAE's difference from the reference; the bound is {100 * TOLERANCE:g} %. In
brackets, the same loop with the scaling avrpid 0.1 chose (the assembly kernel's byte shifts, a 32-bit
integral, 10 significant bits), which refused some of these gains outright.

{table(progress)}

The plants and gains (plant-file format; [pid] keys):

{plant_lines}

{retune_paragraph()}

Every factor of these loops is exact or keeps at least 12 significant bits. Where a term needs it, the
generator shifts its product by any number of bits and keeps the integral in 64 bits
(`PID_L<k>_WIDE_INTEGRAL`); the header lists the chosen scaling and each factor's bits.
"""


BEGIN = "<!-- accuracy:begin -->"
END = "<!-- accuracy:end -->"


def readme_with_summary(readme: str) -> str:
    """``readme`` with the text between the accuracy markers replaced by summary()."""
    start, end = readme.index(BEGIN) + len(BEGIN), readme.index(END)
    return readme[:start] + "\n" + summary() + "\n" + readme[end:]
