"""Processor-in-the-loop scenarios: a controller configuration, a plant, a schedule and bounds.

One TOML file holds everything: the [pid], [output] and [target] tables of a
controller configuration (see config.py), plus

    [plant]                      a plant as plant files give it (see plants.py): type = "fopdt",
                                 "sopdt", "integrating" or "transfer_function"; the dead time in
                                 whole sample periods (the PIL plant delays by whole samples)
    [scenario]                   duration (s), setpoints = [[time, counts], ...],
                                 loads = [[time, counts], ...] added to the plant input
    [bounds]                     the pass/fail limits the report checks
    [autotune]                   optional: the firmware tunes itself first (the autotuning demo), with
                                 this relay experiment and rule (see AUTOTUNE_KEYS)
    [noise]                      optional: kind = "uniform" (an integer of −size..size counts added to
                                 each reading) or "gaussian" (σ = size counts, before the ADC), seed
    [faults]                     optional: sensor_stuck_at (s: the ADC keeps that reading),
                                 actuator_open_at (s: the plant no longer sees the output)
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from avrpid import autotune
from avrpid.gen import config, factors
from avrpid.gen.config import ConfigError
from avrpid.sim import plants
from avrpid.sim import simulation as sim

CONTROLLER_TABLES = ("pid", "input", "output", "anti_windup", "target")

#: Bound name -> (default, meaning); every bound is an upper limit. A bound without a default that a scenario
#: does not state is not checked, and the reports say so.
BOUNDS: dict[str, tuple[float | None, str]] = {
    "max_deviation_from_ideal": (None, "|y PIL − y ideal float loop|, counts"),
    "max_deviation_from_host": (None, "|y PIL − y host fixed-point loop|, counts"),
    "max_overshoot": (None, "overshoot of each setpoint step, fraction of the step"),
    "max_settling_time": (None, "2 % settling time of each setpoint step, s"),
    "max_steady_state_error": (None, "mean |error| over the last 10 % of each step, counts"),
    "max_iae": (None, "integral of |error| over each step, counts·s"),
    "max_recovery_time": (None, "after the last load change, s until |y − setpoint| stays within 2 %"),
    "max_cpu_load": (1.0, "busiest sample period's CPU time, fraction of T"),
}


#: [autotune] key -> (required, meaning). Times are seconds, counts are the measurement's (the output's for
#: bias, amplitude and safe_output); the band is [min, max].
AUTOTUNE_KEYS: dict[str, tuple[bool, str]] = {
    "setpoint": (True, "the relay switches around it, counts"),
    "hysteresis": (True, "counts beyond the setpoint before the relay switches"),
    "bias": (True, "the relay's starting centre, output counts"),
    "amplitude": (True, "d: the relay outputs bias ± d"),
    "safe_output": (True, "the output after an abort"),
    "band": (True, "[min, max]: the measurement must stay within it"),
    "response_counts": (True, "the move towards the relay's push that counts as progress"),
    "response_timeout": (True, "s without progress before a no-response abort"),
    "half_cycle_timeout": (True, "s a half-cycle may last"),
    "agree_cycles": (False, "cycles in a row that must agree (default 3)"),
    "max_cycles": (False, "cycles at most (default 20)"),
    "tolerance": (False, "how closely they agree, a fraction of their mean (default 8/256)"),
    "fixed_bias": (False, "true: the bias does not adapt (an asymmetric relay)"),
    "rule": (True, f"the tuning rule: {', '.join(autotune.RULES)}"),
}
NOISE_KINDS = ("uniform", "gaussian")


@dataclass(frozen=True)
class Autotune:
    """A scenario's relay experiment and the rule that turns it into gains."""

    config: autotune.Config
    rule: str


@dataclass(frozen=True)
class Noise:
    kind: str  # NOISE_KINDS
    size: float  # counts
    seed: int

    def generator(self) -> Callable[[], float]:
        """Each call: the next reading's noise, counts (uniform: a whole number)."""
        rng = random.Random(self.seed)
        if self.kind == "uniform":
            size = int(self.size)
            return lambda: float(rng.randint(-size, size))
        return lambda: rng.gauss(0.0, self.size)


@dataclass(frozen=True)
class Faults:
    sensor_stuck_at: float | None = None
    actuator_open_at: float | None = None


def _level_at(schedule: tuple[tuple[float, float], ...], time: float) -> float:
    """The value of a step schedule at ``time``: its last entry at or before it, 0 before the first."""
    return next((level for start, level in reversed(schedule) if start <= time), 0)


@dataclass(frozen=True)
class Scenario:
    name: str
    path: Path
    text: str
    derived: factors.Derived
    plant_model: plants.Plant
    duration: float
    setpoints: tuple[tuple[float, int], ...]
    loads: tuple[tuple[float, float], ...]
    bounds: dict[str, float | None]
    #: A cascade: the outer controller (``derived`` is then the inner one) and the plant from the inner
    #: loop's measurement to the outer one's.
    outer: factors.Derived | None = None
    outer_plant_model: plants.Plant | None = None
    autotune: Autotune | None = None
    noise: Noise | None = None
    faults: Faults = Faults()

    @property
    def controllers(self) -> list[factors.Derived]:
        """What the firmware's header holds, in its order."""
        return [self.derived] if self.outer is None else [self.outer, self.derived]

    @property
    def sample_period(self) -> float:
        """The firmware's timer period: the controller's, or the inner loop's."""
        return self.derived.config.gains.sample_period

    def cascade_plant(self) -> tuple[sim.LinearPlant, list[float]]:
        """For a cascade, the two plants in series as one, output the inner measurement, and the output
        vector of the outer measurement."""
        assert self.outer_plant_model is not None
        inner_a, inner_b, inner_c = self.plant_model.state_space()
        outer_a, outer_b, outer_c = self.outer_plant_model.state_space()
        inner_n, outer_n = len(inner_a), len(outer_a)
        a = [[*row, *[0.0] * outer_n] for row in inner_a]
        a += [[gain * value for value in inner_c] + row for gain, row in zip(outer_b, outer_a)]
        dead_time = self.plant_model.dead_time_split(self.sample_period)[0]
        combined = sim.LinearPlant("cascade", a, [*inner_b, *[0.0] * outer_n], [*inner_c, *[0.0] * outer_n],
                                   self.sample_period, dead_time)
        return combined, [*[0.0] * inner_n, *outer_c]

    @property
    def samples(self) -> int:
        return round(self.duration / self.sample_period)

    @property
    def plant_kind(self) -> str:
        return self.plant_model.kind

    def plant(self) -> sim.LinearPlant:
        """A fresh plant, discretised at the sample period (the continuous model rides along)."""
        return self.plant_model.sampled(self.sample_period)

    def setpoint_at(self, time: float) -> int:
        return int(_level_at(self.setpoints, time))

    def load_at(self, time: float) -> float:
        return _level_at(self.loads, time)

    def sampled(self, schedule: Callable[[float], float]) -> list[float]:
        return [schedule(index * self.sample_period) for index in range(self.samples)]


def _number(table: dict[str, Any], key: str, field: str) -> float:
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(field, f"must be a finite number, got {value!r}")
    return float(value)


def _schedule(table: dict[str, Any], key: str, duration: float, limits: tuple[float, float]) -> tuple:
    field = f"scenario.{key}"
    entries = table.get(key, [])
    if not isinstance(entries, list):
        raise ConfigError(field, "must be a list of [time, value] pairs")
    schedule = []
    for index, entry in enumerate(entries):
        if not (isinstance(entry, list) and len(entry) == 2):
            raise ConfigError(f"{field}[{index}]", f"must be a [time, value] pair, got {entry!r}")
        time = _number({"t": entry[0]}, "t", f"{field}[{index}] time")
        value = _number({"v": entry[1]}, "v", f"{field}[{index}] value")
        if not 0 <= time < duration:
            raise ConfigError(f"{field}[{index}]", f"time {time:g} s is outside 0..{duration:g} s")
        if schedule and time <= schedule[-1][0]:
            raise ConfigError(f"{field}[{index}]", "times must increase")
        if not limits[0] <= value <= limits[1]:
            raise ConfigError(f"{field}[{index}]", f"value {value:g} is outside {limits[0]:g}..{limits[1]:g}")
        schedule.append((time, value))
    return tuple(schedule)


def _cascade(document: dict[str, Any], path: Path) -> tuple[factors.Derived, factors.Derived, plants.Plant]:
    """The inner and outer controllers of a cascade scenario, and its outer plant."""
    names = list(document.get("controller", {}))
    if sorted(names) != ["inner", "outer"]:
        raise ConfigError("controller", "a cascade scenario has [controller.outer] and [controller.inner] "
                          f"(got {', '.join(names) or 'none'}); the demo firmware runs them by those names")
    controllers = factors.derive_all(config.controllers_from_document(
        {key: document[key] for key in ("controller", "target") if key in document}, path.as_posix()))
    by_name = {item.config.name: item for item in controllers}
    outer_plant = plants.from_table(document.get("outer_plant"), "outer_plant")
    if outer_plant.dead_time:
        raise ConfigError("outer_plant.dead_time", "must be 0: the outer plant is driven by the inner "
                          "plant's output, continuously")
    return by_name["inner"], by_name["outer"], outer_plant


def parse(text: str, path: Path) -> Scenario:
    document = config.read_toml(text)
    cascade = "controller" in document
    known = ("controller", "target", "plant", "outer_plant") if cascade else (*CONTROLLER_TABLES, "plant")
    extra = ("scenario", "bounds", "autotune", "noise", "faults")
    for key in document:
        if key not in (*known, *extra):
            raise ConfigError(key, f"unknown key; allowed: {', '.join((*known, *extra))}")
    outer = outer_plant = None
    if cascade:
        derived, outer, outer_plant = _cascade(document, path)
    else:
        derived = factors.derive(config.from_document(
            {key: document[key] for key in CONTROLLER_TABLES if key in document}, path.as_posix()))
    period = derived.config.gains.sample_period

    plant = plants.from_table(document.get("plant"))
    if plant.dead_time_split(period)[1]:
        raise ConfigError("plant.dead_time", f"must be a whole number of sample periods ({period:g} s) in a "
                          "scenario: the processor-in-the-loop plant delays its input by whole samples")

    table = document.get("scenario", {})
    for key in table:
        if key not in ("duration", "setpoints", "loads"):
            raise ConfigError(f"scenario.{key}", "unknown key; allowed: duration, setpoints, loads")
    duration = _number(table, "duration", "scenario.duration")
    if duration <= 0:
        raise ConfigError("scenario.duration", "must be > 0 seconds")
    # The demo app reads the setpoint with its 10-bit ADC.
    setpoints = tuple((time, int(value)) for time, value in _schedule(table, "setpoints", duration, (0, 1023)))
    if not setpoints:
        raise ConfigError("scenario.setpoints", "give at least one [time, counts] step")
    loads = _schedule(table, "loads", duration, (-1e6, 1e6))

    bounds_table = document.get("bounds", {})
    bounds: dict[str, float | None] = {}
    for key in bounds_table:
        if key not in BOUNDS:
            raise ConfigError(f"bounds.{key}", f"unknown bound; allowed: {', '.join(BOUNDS)}")
        bounds[key] = _number(bounds_table, key, f"bounds.{key}")
    bounds = {key: bounds.get(key, default) for key, (default, _) in BOUNDS.items()}
    tune = _autotune(document["autotune"], derived) if "autotune" in document else None
    if tune is not None and cascade:
        raise ConfigError("autotune", "the autotuning demo runs one controller; remove [autotune] or the cascade")
    return Scenario(path.stem, path, text, derived, plant, duration, setpoints, loads, bounds, outer, outer_plant,
                    tune, _noise(document.get("noise")), _faults(document.get("faults", {}), duration))


def _table(value: Any, field: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(field, "must be a table")
    return value


def _integer(table: dict[str, Any], key: str, field: str, low: int, high: int) -> int:
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(field, f"must be a whole number within {low}..{high}, got {value!r}")
    return value


def _samples(table: dict[str, Any], key: str, period: float) -> int:
    """A time in seconds as whole samples, 1..32767."""
    field = f"autotune.{key}"
    seconds = _number(table, key, field)
    samples = round(seconds / period)
    if not 1 <= samples <= autotune.HALF_CYCLE_MAX:
        raise ConfigError(field, f"{seconds:g} s is {samples} samples of {period:g} s; give "
                          f"1..{autotune.HALF_CYCLE_MAX} samples' worth")
    return samples


def _autotune(value: Any, derived: factors.Derived) -> Autotune:
    table = _table(value, "autotune")
    for key in table:
        if key not in AUTOTUNE_KEYS:
            raise ConfigError(f"autotune.{key}", f"unknown key; allowed: {', '.join(AUTOTUNE_KEYS)}")
    for key, (required, meaning) in AUTOTUNE_KEYS.items():
        if required and key not in table:
            raise ConfigError(f"autotune.{key}", f"missing: give {meaning}")
    if not derived.config.run_time_scaling:
        raise ConfigError("pid.scaling", 'must be "run-time" with [autotune]: the tuned gains bring their own '
                          "scaling, which pid_set_params() takes only then")
    rule = table["rule"]
    if rule not in autotune.RULES:
        raise ConfigError("autotune.rule", f"unknown rule {rule!r}; choose one of {', '.join(autotune.RULES)}")
    band = table["band"]
    if not (isinstance(band, list) and len(band) == 2):
        raise ConfigError("autotune.band", f"must be [min, max] in counts, got {band!r}")
    period = derived.config.gains.sample_period
    counts = (-32767, 32767)
    cfg = derived.config
    fixed = table.get("fixed_bias", False)
    if not isinstance(fixed, bool):
        raise ConfigError("autotune.fixed_bias", f"must be true or false, got {fixed!r}")
    tolerance = _number(table, "tolerance", "autotune.tolerance") if "tolerance" in table else 8 / 256
    if not 1 <= round(tolerance * 256) <= 255:
        raise ConfigError("autotune.tolerance", f"{tolerance:g} is not within 1/256..255/256")
    tuner = autotune.Config(
        sample_period_us=round(period * 1e6),
        setpoint=_integer(table, "setpoint", "autotune.setpoint", *counts),
        hysteresis=_integer(table, "hysteresis", "autotune.hysteresis", 0, 32767),
        bias=_integer(table, "bias", "autotune.bias", *counts),
        amplitude=_integer(table, "amplitude", "autotune.amplitude", 1, 32767),
        output_min=cfg.output_min, output_max=cfg.output_max,
        safe_output=_integer(table, "safe_output", "autotune.safe_output", cfg.output_min, cfg.output_max),
        band_min=_integer({"v": band[0]}, "v", "autotune.band[0]", *counts),
        band_max=_integer({"v": band[1]}, "v", "autotune.band[1]", *counts),
        response_counts=_integer(table, "response_counts", "autotune.response_counts", 1, 32767),
        response_timeout=_samples(table, "response_timeout", period),
        half_cycle_timeout=_samples(table, "half_cycle_timeout", period),
        agree_cycles=_integer(table, "agree_cycles", "autotune.agree_cycles", 2, autotune.AGREE_CYCLES_MAX)
        if "agree_cycles" in table else 3,
        max_cycles=_integer(table, "max_cycles", "autotune.max_cycles", 2, 255) if "max_cycles" in table else 20,
        tolerance=round(tolerance * 256),
        options=(autotune.FIXED_BIAS if fixed else 0) | (autotune.REVERSE if cfg.structure.reverse else 0))
    refusal = tuner.refusal()
    if refusal is not None:
        raise ConfigError("autotune", f"the device would refuse this experiment: {refusal}")
    return Autotune(tuner, rule)


def _noise(value: Any) -> Noise | None:
    if value is None:
        return None
    table = _table(value, "noise")
    for key in table:
        if key not in ("kind", "size", "seed"):
            raise ConfigError(f"noise.{key}", "unknown key; allowed: kind, size, seed")
    kind = table.get("kind")
    if kind not in NOISE_KINDS:
        raise ConfigError("noise.kind", f"must be one of {', '.join(NOISE_KINDS)}, got {kind!r}")
    size = _number(table, "size", "noise.size")
    if size < 0 or (kind == "uniform" and size != int(size)):
        raise ConfigError("noise.size", "must be >= 0 counts (a whole number for uniform noise)")
    return Noise(kind, size, _integer(table, "seed", "noise.seed", 0, 2**31) if "seed" in table else 1)


def _faults(value: Any, duration: float) -> Faults:
    table = _table(value, "faults")
    times: dict[str, float] = {}
    for key in table:
        if key not in ("sensor_stuck_at", "actuator_open_at"):
            raise ConfigError(f"faults.{key}", "unknown key; allowed: sensor_stuck_at, actuator_open_at")
        times[key] = _number(table, key, f"faults.{key}")
        if not 0 <= times[key] < duration:
            raise ConfigError(f"faults.{key}", f"{times[key]:g} s is outside the scenario's 0..{duration:g} s")
    return Faults(**times)


def load(path: Path | str) -> Scenario:
    path = Path(path)
    return parse(config.read_file(path), path)
