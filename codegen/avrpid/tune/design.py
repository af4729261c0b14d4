"""avrpid tune's work: a rule's gains for a plant, written as a configuration that ``avrpid gen`` accepts."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TextIO

from avrpid.gen import config, factors
from avrpid.gen.config import ConfigError
from avrpid.sim.plants import Plant
from avrpid.tune import loop, rules

if TYPE_CHECKING:
    from avrpid.tune.experiment import Experiment

#: Tables of --base that the tuned configuration keeps as they are.
KEPT_TABLES = ("input", "output", "anti_windup", "target")
#: The maximum sensitivity a rule was designed for, where it has one.
DESIGN_MS = {"amigo": 1.4}
MIGO_DEFAULT_MS = 1.4
#: migo's --ms: below 1.1 there is hardly any loop gain left; above 2 the loop is fragile.
MIGO_MS_RANGE = (1.1, 2.0)


UsageError = rules.UsageError
@dataclass(frozen=True)
class Request:
    rule: str
    controller: str
    sample_period: float
    tau_c: float | None = None  # simc
    closed_loop_time: float | None = None  # lambda's λ
    ms: float | None = None  # migo's bound on the maximum sensitivity (default MIGO_DEFAULT_MS)

    @property
    def design_ms(self) -> float | None:
        """The Ms the rule aims at, where it has one."""
        if self.rule == "migo":
            return self.ms if self.ms is not None else MIGO_DEFAULT_MS
        return DESIGN_MS.get(self.rule)


def gains_for(plant: Plant, request: Request) -> rules.Gains:
    """The rule's gains for ``plant`` (standard form, positive: the direction comes from the plant's sign)."""
    rule, controller, period = request.rule, request.controller, request.sample_period
    if request.tau_c is not None and rule != "simc":
        raise UsageError("--tau-c: only the simc rule has a closed-loop time constant; remove it")
    if request.closed_loop_time is not None and rule != "lambda":
        raise UsageError("--lambda: only the lambda rule takes λ; remove it or use --rule lambda")
    if request.ms is not None and rule != "migo":
        raise UsageError("--ms: only the migo rule takes a bound on Ms; remove it or use --rule migo")
    for name, value in (("--tau-c", request.tau_c), ("--lambda", request.closed_loop_time)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise UsageError(f"{name}: must be > 0 seconds (got {value:g})")
    low, high = MIGO_MS_RANGE
    if request.ms is not None and not low <= request.ms <= high:
        raise UsageError(f"--ms: must be between {low:g} and {high:g} (got {request.ms:g}); 1.4 is robust, "
                         "2 the limit of a fragile loop")
    if rule in ("zn-table", "tyreus-luyben"):
        try:
            point = loop.ultimate_point(plant.sampled(period), reverse=plant.static_gain < 0)
        except ValueError as error:
            raise ConfigError("plant", f"{error}; use a model-based rule (amigo, simc, lambda)") from None
        if rule == "zn-table":
            return rules.zn_table(controller, point.gain, point.period)
        return rules.tyreus_luyben(controller, point.gain, point.period)
    if rule == "simc":
        model = rules.reduce(plant, period, keep_second_lag=controller == "PID")
        gains = rules.simc(controller, model, request.tau_c)
    elif rule == "amigo":
        gains = rules.amigo(controller, rules.reduce(plant, period))
    elif rule == "migo":
        gains = migo_gains(plant, controller, period, request.design_ms or MIGO_DEFAULT_MS)
    else:
        gains = rules.lambda_tuning(controller, rules.reduce(plant, period), request.closed_loop_time)
    return _positive(gains)


def migo_gains(plant: Plant, controller: str, period: float, ms: float) -> rules.Gains:
    """MIGO from AMIGO's gains on the same model, with AMIGO's setpoint weight."""
    from avrpid.tune import migo

    if controller not in ("PI", "PID"):
        raise rules.controller_error("migo", controller, ("PI", "PID"))
    model = rules.reduce(plant, period)
    start = _positive(rules.amigo(controller, model))
    kd = start.kp * start.td if start.td else 0.0
    result = migo.design(plant, period, ms, (start.kp, start.kp / (start.ti or math.inf), kd))
    ti = result.kp / result.ki
    td = result.kd / result.kp if result.kd else None
    note = (f"Ki = {result.ki:.6g}/s, the largest with Ms <= {ms:g} on the sampled loop (Ms {result.ms:.4g} before "
            f"quantisation), from AMIGO's gains on the model {model.describe()} ({model.derivation})")
    return rules.Gains(result.kp, ti, td, start.b, result.n, note)


def experiment_gains(plant: Plant, request: Request, progress: TextIO | None = None) -> tuple[rules.Gains, Experiment]:
    """The ultimate-point rule on Kc and Pc from the virtual Ziegler–Nichols experiment (experiment.py)."""
    from avrpid.tune import experiment

    if request.rule not in ("zn-table", "tyreus-luyben"):
        raise UsageError(f"--experiment: finds Kc and Pc, which zn-table and tyreus-luyben read; {request.rule} "
                         "reads a model: remove --experiment or use --rule zn-table")
    if request.rule == "tyreus-luyben":
        rules.tyreus_luyben(request.controller, 1.0, 1.0)  # refuses P and PD before the experiment runs
    found = experiment.run(plant, request.sample_period, progress)
    source = f"the virtual Ziegler–Nichols experiment ({len(found.trials)} trials of pid.c in the loop)"
    if request.rule == "zn-table":
        gains = rules.zn_table(request.controller, found.ultimate_gain, found.ultimate_period)
    else:
        gains = rules.tyreus_luyben(request.controller, found.ultimate_gain, found.ultimate_period)
    return rules.Gains(gains.kp, gains.ti, gains.td, gains.b, gains.n, f"{gains.note}, from {source}"), found


def _positive(gains: rules.Gains) -> rules.Gains:
    """Model-based gains carry the plant gain's sign; pid.c takes |Kp| and a direction instead."""
    return rules.Gains(abs(gains.kp), gains.ti, gains.td, gains.b, gains.n, gains.note)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a TOML basic string for any text without control codes
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(item) for item in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def _table(name: str, table: dict[str, Any]) -> list[str]:
    lines = [f"[{name}]"]
    for key, value in table.items():
        if isinstance(value, dict):
            raise ConfigError(f"{name}.{key}", "a nested table here cannot be carried over; remove it from --base")
        lines.append(f"{key} = {_toml_value(value)}")
    return lines


def digest(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def configuration(gains: rules.Gains, plant: Plant, plant_path: str, plant_text: str, request: Request,
                  base: dict[str, Any] | None) -> str:
    """The configuration's TOML text: the rule's [pid] and --base's other tables, with its origin in comments."""
    pid: dict[str, Any] = {"sample_period": request.sample_period, "kp": gains.kp}
    if gains.ti is not None:
        pid["ti"] = gains.ti
    if gains.td is not None:
        pid["td"] = gains.td
    if gains.b is not None:
        pid["b"] = gains.b
    if gains.n is not None:
        pid["n"] = gains.n
    if plant.static_gain < 0:
        pid["direction"] = "reverse"
    lines = [
        f"# Generated by avrpid tune: rule {request.rule}, {request.controller}, T = {request.sample_period:g} s.",
        f"# Plant: {plant_path} (SHA-256 {digest(plant_text)}).",
        f"# The rule read: {gains.note}.",
        "",
        *_table("pid", pid),
    ]
    for name in KEPT_TABLES:
        if base and name in base:
            lines += ["", *_table(name, base[name])]
    return "\n".join(lines) + "\n"


def derive(text: str, source: str) -> factors.Derived:
    """Validate a tuned configuration as ``avrpid gen`` will."""
    return factors.derive(config.parse(text, source))


def read_base(text: str) -> dict[str, Any]:
    """--base: any valid configuration; only its KEPT_TABLES are used."""
    document = config.read_toml(text)
    config.from_document(document, "base")
    return document
