"""The margins and predicted responses of a configuration's loop on a plant, and their printed summary."""

from __future__ import annotations

import math
from dataclasses import dataclass

from avrpid.gen.factors import Derived
from avrpid.sim.plants import Plant
from avrpid.tune import loop

#: Above this maximum sensitivity a loop is fragile: a warning says so.
MS_WARNING = 2.0
#: A rule whose loop misses the Ms it was designed for by more than this is warned about.
DESIGN_MS_TOLERANCE = 0.1


@dataclass(frozen=True)
class Analysis:
    margins: loop.Margins
    step: loop.Response
    load: loop.Response
    step_size: float
    load_size: float


def quantised_loop(derived: Derived, plant: Plant) -> loop.Loop:
    """The loop with the generated header's factors on ``plant`` sampled at the configuration's T."""
    sampled = plant.sampled(derived.config.gains.sample_period)
    return loop.Loop(loop.SampledPlant.of(sampled), loop.quantised(derived))


def analyse(derived: Derived, plant: Plant, step: float, load: float, duration: float | None = None) -> Analysis:
    closed = quantised_loop(derived, plant)
    samples = round(duration / closed.sample_period) + 1 if duration else None
    return Analysis(loop.margins(closed), loop.step_response(closed, step, samples),
                    loop.load_response(closed, load, samples), step, load)


def _frequency(value: float | None) -> str:
    return f" at {value:.4g} rad/s" if value is not None else ""


def summary(analysis: Analysis) -> list[str]:
    margins, step, load = analysis.margins, analysis.step, analysis.load
    if not margins.stable:
        return ["the closed loop is UNSTABLE with these gains on this plant (quantised factors, sampled loop); "
                f"Ms = {margins.ms:.3g}"]
    decibels = 20 * math.log10(margins.gain_margin)
    gain_margin = "inf (the phase never reaches -180°)" if math.isinf(margins.gain_margin) else \
        f"{margins.gain_margin:.3g} ({decibels:.1f} dB){_frequency(margins.phase_crossover)}"
    phase_margin = "inf (|L| never crosses 1)" if math.isinf(margins.phase_margin) else \
        f"{margins.phase_margin:.1f}°{_frequency(margins.gain_crossover)}"
    return [
        f"Ms = {margins.ms:.3f}{_frequency(margins.ms_frequency)} (maximum sensitivity, quantised factors, "
        "sampled loop)",
        f"gain margin = {gain_margin}",
        f"phase margin = {phase_margin}",
        f"setpoint step of {analysis.step_size:g} counts (linear prediction): overshoot {100 * step.overshoot:.1f} %, "
        f"settling time {step.settling_time:.4g} s (2 %), IAE {step.iae:.4g} counts·s",
        f"load step of {analysis.load_size:g} counts at the plant input: peak deviation {load.peak:.4g} counts, "
        f"settling time {load.settling_time:.4g} s (2 % of the peak), IAE {load.iae:.4g} counts·s",
    ]


def warnings(analysis: Analysis, rule: str | None = None, design_ms: float | None = None) -> list[str]:
    """What the user should know about the loop; with the rule and its design Ms, whether it holds that Ms."""
    suggestion = f"; --rule migo --ms {design_ms:g} holds Ms on the sampled loop" if design_ms and rule != "migo" \
        else ""
    if not analysis.margins.stable:
        return [f"the loop is unstable: choose another rule or controller{suggestion}"]
    found = []
    if analysis.margins.ms > MS_WARNING:
        found.append(f"Ms = {analysis.margins.ms:.3g} exceeds {MS_WARNING:g}: the loop is fragile (small changes in "
                     "the plant can make it ring or go unstable); a more cautious rule or a larger --tau-c/--lambda "
                     "helps")
    if design_ms is not None and abs(analysis.margins.ms - design_ms) > DESIGN_MS_TOLERANCE:
        side = "above" if analysis.margins.ms > design_ms else "below"
        what = "less robust" if side == "above" else "slower"
        found.append(f"Ms = {analysis.margins.ms:.3g} is {side} {rule}'s design Ms of {design_ms:g} by more than "
                     f"{DESIGN_MS_TOLERANCE:g}: the loop is {what} than the rule intends{suggestion}")
    return found
