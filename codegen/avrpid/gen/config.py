"""Read and validate a controller configuration (TOML) into physical gains.

Every problem raises :class:`ConfigError` naming the offending field and the
fix, so the CLI can print one line and exit 2 without touching any output.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

INT16_MIN = -32768
INT16_MAX = 32767

#: AVR221 Table 2-1: controller -> (Kp / Kc, Ti / Pc, Td / Pc); 0 means "no such action".
ZIEGLER_NICHOLS: dict[str, tuple[float, float, float]] = {
    "P": (0.5, 0.0, 0.0),
    "PI": (0.45, 0.85, 0.0),
    "PD": (0.65, 0.0, 0.12),
    "PID": (0.65, 0.5, 0.12),
}

#: An avr-gcc -mmcu name: the header does not depend on it, the firmware build checks it with avr-gcc.
MCU_NAME = re.compile(r"[a-z][a-z0-9]*")
#: The data-sheet maximum clock of the fastest 8-bit AVRs (ATxmega); other parts stop at 20 MHz.
F_CPU_MAX_XMEGA = 32_000_000
F_CPU_MAX = 20_000_000
#: pid_step takes about 200 cycles; a sample period below this is not one an 8-bit AVR can keep.
SAMPLE_PERIOD_MIN = 1e-5

#: A controller's name in [controller.NAME]: it becomes part of C identifiers (pid_NAME_step, PID_NAME_...).
CONTROLLER_NAME = re.compile(r"[a-z][a-z0-9_]{0,23}")
#: The tables that describe one controller, at the top level of a file or in each [controller.NAME].
CONTROLLER_TABLES = ("pid", "input", "output", "anti_windup")

_ALLOWED_KEYS: dict[str, set[str]] = {
    "": {"pid", "input", "output", "anti_windup", "target", "controller"},
    "pid": {"sample_period", "kp", "ti", "td", "ki", "kd", "ziegler_nichols", "b", "c", "n", "direction", "scaling"},
    "pid.ziegler_nichols": {"controller", "kc", "pc"},
    "input": {"min", "max"},
    "output": {"min", "max", "max_i_term"},
    "anti_windup": {"method", "kt", "tt"},
    "target": {"mcu", "f_cpu"},
}


class ConfigError(ValueError):
    """A configuration problem: ``field`` names the key (empty: the file as a whole), the message the fix."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field
        self.message = message

    def within(self, prefix: str) -> ConfigError:
        """The same error for a key inside the table ``prefix``."""
        return ConfigError(f"{prefix}.{self.field}" if self.field else prefix, self.message)


@dataclass(frozen=True)
class Gains:
    """Physical gains of the ideal parallel controller u = Kp·e + Ki·∫e + Kd·de/dt."""

    sample_period: float  # T, seconds
    kp: float
    ki: float  # per second (Kp/Ti)
    kd: float  # seconds (Kp·Td)
    ti: float = 0.0  # seconds, where the gains were given as Ti (kp/ki otherwise): the exact rule uses it
    td: float = 0.0  # seconds, where given as Td

    @property
    def per_sample(self) -> tuple[float, float, float]:
        """Kp, Ki·T and Kd/T: what the P, I and D factors represent, per count of error and per sample."""
        return self.kp, self.ki * self.sample_period, self.kd / self.sample_period


ANTI_WINDUP_METHODS = ("clamp", "back-calculation")
#: pid.scaling: compiled into the layout where it can be (the default), or data in the parameters.
SCALINGS = ("fixed", "run-time")
DIRECTIONS = ("direct", "reverse")


@dataclass(frozen=True)
class Structure:
    """How the terms are formed, beyond the gains: weights, filter, direction, anti-windup."""

    setpoint_weight_p: float = 1.0  # b
    setpoint_weight_d: float = 0.0  # c
    filter_ratio: float | None = None  # N: the derivative filter's time constant is Td/N; None = off
    reverse: bool = False
    anti_windup: str = "clamp"
    tracking_time: float | None = None  # Tt in seconds, with back-calculation


@dataclass(frozen=True)
class Config:
    source: str  # the path as the user gave it, for provenance
    gains: Gains
    gains_origin: str  # human-readable: how the gains were given
    term_fields: tuple[str, str, str]  # config field behind the P, I and D factor
    output_min: int
    output_max: int
    max_i_term: int | None  # output units; None = default (see factors.py)
    mcu: str
    f_cpu: int
    structure: Structure = Structure()
    input_range: tuple[int, int] | None = None  # measurement (and setpoint) counts; None = not given
    name: str = ""  # [controller.NAME]'s NAME; "" for a file with one controller at its top level
    run_time_scaling: bool = False  # pid.scaling = "run-time": the scaling is data in the parameters


def _number(table: dict[str, Any], key: str, field: str) -> float | None:
    if key not in table:
        return None
    value = table[key]
    # bool is an int subclass in Python; `kp = true` is a typo, not a gain of 1.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(field, f"must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(field, f"must be a finite number, got {value!r}")
    return float(value)


def _integer(table: dict[str, Any], key: str, field: str) -> int | None:
    if key not in table:
        return None
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(field, f"must be an integer, got {value!r}")
    return value


def _non_negative(value: float | None, field: str, meaning_of_zero: str) -> float:
    if value is None:
        return 0.0
    if value < 0:
        raise ConfigError(field, f"must be >= 0 (got {value:g}); {meaning_of_zero}")
    return value


def _check_keys(table: dict[str, Any], section: str) -> None:
    allowed = _ALLOWED_KEYS[section]
    for key, value in table.items():
        field = f"{section}.{key}" if section else key
        if key not in allowed:
            raise ConfigError(field, f"unknown key; allowed here: {', '.join(sorted(allowed))}")
        nested = f"{section}.{key}" if section else key
        if nested in _ALLOWED_KEYS:
            if not isinstance(value, dict):
                raise ConfigError(field, "must be a table, e.g. [" + nested + "]")
            _check_keys(value, nested)


def _gains(pid: dict[str, Any]) -> tuple[Gains, str, tuple[str, str, str]]:
    period = _number(pid, "sample_period", "pid.sample_period")
    if period is None:
        raise ConfigError("pid.sample_period", "missing; give the sample period T in seconds")
    if period <= 0:
        raise ConfigError("pid.sample_period", f"must be > 0 seconds (got {period:g})")
    if period < SAMPLE_PERIOD_MIN:
        raise ConfigError("pid.sample_period", f"{period:g} s is shorter than one pid_step on an 8-bit AVR "
                          f"(about 200 cycles); use {SAMPLE_PERIOD_MIN:g} s or more")

    given = [key for key in ("kp", "ti", "td", "ki", "kd") if key in pid]
    if "ziegler_nichols" in pid:
        if given:
            raise ConfigError(
                "pid.ziegler_nichols",
                f"gains given twice: remove pid.{given[0]} or the [pid.ziegler_nichols] table",
            )
        gains, origin = _ziegler_nichols(pid["ziegler_nichols"], period)
        return gains, origin, ("pid.ziegler_nichols.kc",) * 3

    for standard, parallel in (("ti", "ki"), ("td", "kd")):
        if standard in pid and parallel in pid:
            raise ConfigError(
                f"pid.{parallel}",
                f"gains given twice: give either pid.{standard} (time) or pid.{parallel} (gain)",
            )
    kp = _number(pid, "kp", "pid.kp")
    if kp is None:
        raise ConfigError("pid.kp", "missing; give kp, or a [pid.ziegler_nichols] table")
    if kp < 0:
        raise ConfigError(
            "pid.kp", f"must be >= 0 (got {kp:g}); negative gains are not supported; "
            "for a reverse-acting loop set pid.direction = \"reverse\""
        )
    ti = _non_negative(_number(pid, "ti", "pid.ti"), "pid.ti", "use 0 or omit it for no integral action")
    td = _non_negative(_number(pid, "td", "pid.td"), "pid.td", "use 0 or omit it for no derivative action")
    ki = _non_negative(_number(pid, "ki", "pid.ki"), "pid.ki", "use 0 or omit it for no integral action")
    kd = _non_negative(_number(pid, "kd", "pid.kd"), "pid.kd", "use 0 or omit it for no derivative action")
    if ti > 0:
        ki = kp / ti
    if td > 0:
        kd = kp * td
    origin = ", ".join(f"{key} = {pid[key]!r}" for key in ("kp", "ti", "td", "ki", "kd") if key in pid)
    fields = ("pid.kp", "pid.ki" if "ki" in pid else "pid.ti", "pid.kd" if "kd" in pid else "pid.td")
    return Gains(period, kp, ki, kd, ti, td), origin, fields


def _ziegler_nichols(table: dict[str, Any], period: float) -> tuple[Gains, str]:
    controller = table.get("controller")
    if controller not in ZIEGLER_NICHOLS:
        raise ConfigError(
            "pid.ziegler_nichols.controller",
            f"must be one of {', '.join(repr(name) for name in ZIEGLER_NICHOLS)} (got {controller!r})",
        )
    kc = _number(table, "kc", "pid.ziegler_nichols.kc")
    pc = _number(table, "pc", "pid.ziegler_nichols.pc")
    if kc is None or kc <= 0:
        raise ConfigError("pid.ziegler_nichols.kc", "give the ultimate gain Kc, a number > 0")
    if pc is None or pc <= 0:
        raise ConfigError("pid.ziegler_nichols.pc", "give the ultimate period Pc in seconds, a number > 0")
    kp_ratio, ti_ratio, td_ratio = ZIEGLER_NICHOLS[controller]
    kp = kp_ratio * kc
    ti, td = ti_ratio * pc, td_ratio * pc
    ki = kp / ti if ti_ratio else 0.0
    kd = kp * td
    origin = f"Ziegler-Nichols {controller}, Kc = {kc:g}, Pc = {pc:g} s (AVR221 Table 2-1)"
    return Gains(period, kp, ki, kd, ti, td), origin


def _input(table: dict[str, Any]) -> tuple[int, int] | None:
    if not table:
        return None
    limits = []
    for key, default in (("min", INT16_MIN), ("max", INT16_MAX)):
        value = _integer(table, key, f"input.{key}")
        value = default if value is None else value
        if not INT16_MIN <= value <= INT16_MAX:
            raise ConfigError(f"input.{key}", f"must fit int16, {INT16_MIN}..{INT16_MAX} (got {value})")
        limits.append(value)
    if limits[0] >= limits[1]:
        raise ConfigError("input.min", f"must be below input.max (got min = {limits[0]}, max = {limits[1]})")
    return limits[0], limits[1]


def _output(output: dict[str, Any]) -> tuple[int, int, int | None]:
    limits = []
    for key, default in (("min", -INT16_MAX), ("max", INT16_MAX)):
        value = _integer(output, key, f"output.{key}")
        value = default if value is None else value
        if not INT16_MIN <= value <= INT16_MAX:
            raise ConfigError(f"output.{key}", f"must fit int16, {INT16_MIN}..{INT16_MAX} (got {value})")
        limits.append(value)
    low, high = limits
    if low >= high:
        raise ConfigError("output.min", f"must be below output.max (got min = {low}, max = {high})")
    max_i_term = _integer(output, "max_i_term", "output.max_i_term")
    if max_i_term is not None and max_i_term <= 0:
        raise ConfigError(
            "output.max_i_term", f"must be > 0 output units (got {max_i_term}); omit it for the default"
        )
    return low, high, max_i_term


def _target(target: dict[str, Any]) -> tuple[str, int]:
    """The MCU and clock that builds and simulations of this configuration use; the header needs neither."""
    mcu = target.get("mcu", "atmega328p")
    if not isinstance(mcu, str) or not MCU_NAME.fullmatch(mcu):
        raise ConfigError("target.mcu", f"must be an avr-gcc -mmcu name such as \"atmega328p\" (got {mcu!r})")
    f_cpu = _integer(target, "f_cpu", "target.f_cpu")
    f_cpu = 16_000_000 if f_cpu is None else f_cpu
    highest = F_CPU_MAX_XMEGA if mcu.startswith("atxmega") else F_CPU_MAX
    if not 0 < f_cpu <= highest:
        raise ConfigError("target.f_cpu", f"must be 1..{highest} Hz for {mcu} (got {f_cpu})")
    return mcu, f_cpu


def _weight(pid: dict[str, Any], key: str, default: float, needs: float, what: str) -> float:
    field = f"pid.{key}"
    value = _number(pid, key, field)
    if value is None:
        return default
    if not 0.0 <= value <= 1.0:
        raise ConfigError(field, f"must be within 0..1 (got {value:g}); {what}")
    if needs == 0 and value != default:
        raise ConfigError(field, f"weights a term this controller does not have; remove pid.{key} or add that action")
    return value


def _structure(document: dict[str, Any], gains: Gains) -> Structure:
    pid = document["pid"]
    b = _weight(pid, "b", 1.0, gains.kp, "b = 1 is proportional on error, 0 proportional on measurement")
    c = _weight(pid, "c", 0.0, gains.kd, "c = 0 is derivative on measurement (the default), 1 on error")
    filter_ratio = _number(pid, "n", "pid.n")
    if filter_ratio is not None:
        if filter_ratio <= 0:
            raise ConfigError("pid.n", f"must be > 0 (got {filter_ratio:g}); the filter time constant is Td/N, "
                              "typically N = 5..20; omit n for no filter")
        if gains.kd == 0:
            raise ConfigError("pid.n", "filters the derivative, but there is no derivative action; "
                              "remove pid.n or give pid.td")
        if gains.kp == 0:
            raise ConfigError("pid.n", "the filter's time constant is Td/N = Kd/(Kp·N), which needs kp > 0; "
                              "give pid.kp or remove pid.n")
    direction = pid.get("direction", "direct")
    if direction not in DIRECTIONS:
        raise ConfigError("pid.direction", f"must be \"direct\" or \"reverse\" (got {direction!r}); "
                          "reverse is for loops where more output lowers the measurement, such as cooling")

    table = document.get("anti_windup", {})
    kt = _number(table, "kt", "anti_windup.kt")
    tt = _number(table, "tt", "anti_windup.tt")
    if kt is not None and tt is not None:
        raise ConfigError("anti_windup.tt", "given twice: give either kt (1/s) or tt = 1/kt (s), not both")
    method = table.get("method", "clamp")
    if method not in ANTI_WINDUP_METHODS:
        raise ConfigError("anti_windup.method", f"must be \"clamp\" or \"back-calculation\" (got {method!r})")
    tracking_time: float | None = None
    if method == "back-calculation":
        if gains.ki == 0:
            field = "anti_windup.kt" if kt is not None else "anti_windup.tt" if tt is not None else "anti_windup.method"
            raise ConfigError(field, "back-calculation needs integral action; give pid.ti, or use method = \"clamp\"")
        for value, key in ((kt, "kt"), (tt, "tt")):
            if value is not None and value <= 0:
                raise ConfigError(f"anti_windup.{key}", f"must be > 0 (got {value:g})")
        if kt is not None:
            tracking_time = 1.0 / kt
        elif tt is not None:
            tracking_time = tt
        else:
            # Astrom and Hagglund's rule of thumb: Tt = sqrt(Ti*Td), or Ti without derivative action.
            ti = gains.kp / gains.ki
            td = gains.kd / gains.kp if gains.kp else 0.0
            tracking_time = math.sqrt(ti * td) if td else ti
        if tracking_time < gains.sample_period:
            key = "kt" if kt is not None else "tt"
            raise ConfigError(f"anti_windup.{key}", f"tracking time {tracking_time:g} s is below the sample period "
                              f"{gains.sample_period:g} s, which makes the loop ring; use tt >= T (kt <= 1/T)")
    elif kt is not None or tt is not None:
        key = "kt" if kt is not None else "tt"
        raise ConfigError(f"anti_windup.{key}", "only back-calculation has a tracking gain and the default "
                          "method is \"clamp\"; remove it or add method = \"back-calculation\"")
    return Structure(b, c, filter_ratio, direction == "reverse", method, tracking_time)


def read_toml(text: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        # tomllib's message already ends with "(at line L, column C)".
        raise ConfigError("TOML syntax", str(error)) from None


def parse(text: str, source: str) -> Config:
    """Validate TOML ``text``; ``source`` is recorded for provenance and error messages."""
    return from_document(read_toml(text), source)


def from_document(document: dict[str, Any], source: str) -> Config:
    """Validate an already parsed configuration document with one controller at its top level."""
    if "controller" in document:
        raise ConfigError("controller", "this use takes one controller at the top level of the file, "
                          "not [controller.NAME] tables")
    _check_keys(document, "")
    return _controller(document, source, "", document.get("target", {}))


def _controller(document: dict[str, Any], source: str, name: str, target: dict[str, Any]) -> Config:
    if "pid" not in document:
        raise ConfigError("pid", "missing [pid] table with sample_period and gains")
    gains, origin, fields = _gains(document["pid"])
    low, high, max_i_term = _output(document.get("output", {}))
    structure = _structure(document, gains)
    input_range = _input(document.get("input", {}))
    mcu, f_cpu = _target(target)
    scaling = document["pid"].get("scaling", "fixed")
    if scaling not in SCALINGS:
        raise ConfigError("pid.scaling", f"must be \"fixed\" or \"run-time\" (got {scaling!r}); run-time makes the "
                          "scaling data in the parameters, so that pid_set_params() and pid_params_from_gains() "
                          "can change it")
    return Config(source, gains, origin, fields, low, high, max_i_term, mcu, f_cpu, structure, input_range, name,
                  scaling == "run-time")


def controllers_from_document(document: dict[str, Any], source: str) -> tuple[Config, ...]:
    """Every controller of a document: its [controller.NAME] tables in file order, or its one controller."""
    if "controller" not in document:
        return (from_document(document, source),)
    stray = sorted(set(document) - {"controller", "target"})
    if stray:
        raise ConfigError(stray[0], "with [controller.NAME] tables, each controller's tables go inside its own "
                          f"(e.g. [controller.NAME.{stray[0]}]); only [target] stays at the top level")
    table = document["controller"]
    if not isinstance(table, dict) or not table:
        raise ConfigError("controller", "give one or more [controller.NAME] tables, e.g. [controller.speed.pid]")
    controllers = []
    for name, body in table.items():
        field = f"controller.{name}"
        if not CONTROLLER_NAME.fullmatch(name):
            raise ConfigError(field, "a controller's name must be lowercase letters, digits and _, starting with "
                              "a letter, at most 24 characters: it becomes part of C names such as pid_NAME_step")
        if not isinstance(body, dict):
            raise ConfigError(field, f"must be a table, e.g. [{field}.pid]")
        try:
            unknown = sorted(set(body) - set(CONTROLLER_TABLES))
            if unknown:
                raise ConfigError(unknown[0], f"unknown key; allowed here: {', '.join(CONTROLLER_TABLES)}")
            _check_keys(body, "")
            controllers.append(_controller(body, source, name, document.get("target", {})))
        except ConfigError as error:
            # Name the controller: "controller.speed.pid.kp", not "pid.kp".
            raise error.within(field) from None
    _check_keys({"target": document.get("target", {})}, "")
    return tuple(controllers)


def parse_controllers(text: str, source: str) -> tuple[Config, ...]:
    """Validate TOML ``text`` with one or more controllers."""
    return controllers_from_document(read_toml(text), source)


def read_file(path: Path) -> str:
    """The text of a configuration or scenario file; an unreadable or binary one is a ConfigError."""
    try:
        return path.read_bytes().decode("utf-8")
    except OSError as error:
        raise ConfigError("", f"cannot read: {error.strerror}") from None
    except UnicodeDecodeError as error:
        raise ConfigError("", f"not a UTF-8 text file (byte {error.start}); give a TOML configuration") from None


def load(path: Path | str) -> Config:
    """Read and validate the configuration file at ``path``."""
    path = Path(path)
    return parse(read_file(path), path.as_posix())
