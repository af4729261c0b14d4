"""What avrpid costs in a firmware: the flash a program links for the functions it calls (the floor), and
what several controllers cost together against each alone, in flash and RAM, built with avr-gcc."""

from __future__ import annotations

import dataclasses
import functools
import re
from dataclasses import dataclass
from pathlib import Path

from avrpid.gen import config as config_module
from avrpid.gen import factors, header
from avrpid.report import reports
from avrpid.targets import avrbuild
from avrpid.targets.avrbuild import Target
from avrpid.targets.paths import AUTOTUNE_SOURCE, AVR_LIBRARY_SOURCES, BUILD, DEFAULT_CONFIG, FIRMWARE

#: The cascade demo's two loops, and the slow-integral PI, whose 48-bit integral makes a layout of its own.
CASCADE = FIRMWARE / "scenarios" / "cascade" / "motor.toml"
SLOW_INTEGRAL = FIRMWARE / "config" / "slow_integral.toml"
FILTERED = FIRMWARE / "config" / "filtered.toml"
#: The Arduino library's general controller, whose sketches set their gains with pid_params_from_gains().
GENERAL = FIRMWARE / "arduino" / "general.toml"
QUADCOPTER = FIRMWARE / "config" / "quadcopter.toml"
#: What the six loops may link, in multiples of what the roll-rate PID links alone: reported, not gated.
QUADCOPTER_BUDGET = 1.5
QUADCOPTER_ALONE = "quadcopter roll-rate PID alone"
QUADCOPTER_SIX = "quadcopter: six loops"
TARGET = Target("atmega328p", "-Os")
#: The program's own objects, which are not avrpid's.
_PROGRAM_PREFIX = "program_"
#: avr-libc's start-up, which links in with the first initialised static of either program.
_STARTUP_PREFIX = "__do_"


@dataclass(frozen=True)
class FootprintRow:
    firmware: str
    controllers: int
    layouts: int
    code: int  # flash bytes of avrpid's functions and the libgcc helpers they call
    separately: int  # the same, summed over builds of one controller each
    largest_alone: int  # the largest of those builds
    library_data: int  # static RAM of avrpid's own (each layout's facts for the shared code)
    states: int  # RAM of the controllers' pid_state_t, together


def _controllers(path: Path, names: tuple[str, ...]) -> list[config_module.Config]:
    """The named controllers of a scenario file (its plant and schedule tables set aside)."""
    document = config_module.read_toml(path.read_text(encoding="utf-8"))
    tables = {key: document[key] for key in ("controller", "target") if key in document}
    by_name = {config.name: config for config in config_module.controllers_from_document(tables, path.as_posix())}
    return [by_name[name] for name in names]


def firmwares() -> dict[str, list[config_module.Config]]:
    """The programs measured: each cascade loop alone and both; three copies of the inner loop, which
    share a layout; the slow-integral PI alone and beside the inner loop; and a quadcopter's roll-rate PID
    alone and its six loops."""
    outer, inner = _controllers(CASCADE, ("outer", "inner"))
    loops = _controllers(QUADCOPTER, ("roll_rate", "pitch_rate", "yaw_rate", "roll", "pitch", "yaw"))
    slow = dataclasses.replace(config_module.load(SLOW_INTEGRAL), name="slow")
    zones = [dataclasses.replace(inner, name=f"zone{index}") for index in (1, 2, 3)]
    return {
        "cascade inner loop (PI) alone": [inner],
        "cascade outer loop (P) alone": [outer],
        "cascade: outer + inner": [outer, inner],
        "three PIs of one layout": zones,
        "slow-integral PI (48-bit integral) alone": [slow],
        "slow-integral PI + cascade inner loop": [slow, inner],
        QUADCOPTER_ALONE: loops[:1],
        QUADCOPTER_SIX: loops,
    }


def program(controllers: list[header.Controller], calls: bool) -> str:
    """C that calls every function of every controller (or, without ``calls``, none of them)."""
    lines = ['#include "pid.h"', "", "volatile int16_t program_input;", "volatile int16_t program_output;"]
    for controller in controllers:
        name = controller.name
        lines += [f"static pid_state_t {_PROGRAM_PREFIX}state_{name};",
                  f"static const pid_params_t {_PROGRAM_PREFIX}params_{name} = {controller.macro_prefix}PARAMS_INIT;"]
    body = []
    if calls:
        for controller in controllers:
            prefix, state = controller.function_prefix, f"&{_PROGRAM_PREFIX}state_{controller.name}"
            body.append(f"    {prefix}init({state}, &{_PROGRAM_PREFIX}params_{controller.name});")
        body.append("    for (;;) {")
        for controller in controllers:
            prefix, state = controller.function_prefix, f"&{_PROGRAM_PREFIX}state_{controller.name}"
            body += [f"        program_output = {prefix}step({state}, program_input, program_input);",
                     "        if (program_input == 1) {",
                     f"            {prefix}set_params({state}, &{_PROGRAM_PREFIX}params_{controller.name});",
                     f"            {prefix}set_manual({state}, program_output);",
                     f"            {prefix}set_automatic({state});",
                     f"            {prefix}reset_integrator({state});",
                     "        }"]
        body.append("    }")
    else:
        # The states and parameters unused, so the linker drops them with avrpid.
        body += [f"    (void){_PROGRAM_PREFIX}state_{controller.name}, (void){_PROGRAM_PREFIX}params_{controller.name};"
                 for controller in controllers]
        body.append("    for (;;) {\n        program_output = program_input;\n    }")
    return "\n".join([*lines, "", "int main(void)", "{", *body, "}", ""])


def _slug(name: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


@functools.cache
def _symbols_added(configs: tuple[config_module.Config, ...], target: Target) -> tuple[int, int, int, int]:
    """(layouts, code, avrpid's data, states) that calling every function adds to the bare program; once
    per set of controllers, which a firmware alone and beside others share."""
    derived = factors.derive_all(configs)
    layouts, controllers = header.controllers_of(derived)
    names = "+".join(config.name for config in configs)
    directory = BUILD / "reports" / "footprint" / _slug(f"{names} {target.slug}")
    header.write_if_changed(directory / "pid_config.h", header.render(derived, names), create_directory=True)
    tables = []
    for calls in (True, False):
        source = directory / f"program_{'calls' if calls else 'none'}.c"
        header.write_if_changed(source, program(controllers, calls), create_directory=True)
        elf = avrbuild.compile_elf([*AVR_LIBRARY_SOURCES, source], source.with_suffix(".elf"), target, [directory])
        tables.append(avrbuild.symbols(elf))
    used, bare = tables
    added = {symbol: entry for symbol, entry in used.items() if symbol not in bare}
    ours = [entry for symbol, entry in added.items() if not symbol.startswith((_PROGRAM_PREFIX, _STARTUP_PREFIX))]
    return (len(layouts), sum(entry.size for entry in ours if entry.code),
            sum(entry.size for entry in ours if not entry.code),
            sum(entry.size for symbol, entry in added.items() if symbol.startswith(f"{_PROGRAM_PREFIX}state_")))


def measure(name: str, configs: list[config_module.Config], target: Target = TARGET) -> FootprintRow:
    layouts, code, library_data, states = _symbols_added(tuple(configs), target)
    alone = [_symbols_added((config,), target)[1] for config in configs]
    return FootprintRow(name, len(configs), layouts, code, sum(alone), max(alone), library_data, states)


def quadcopter_ratio(rows: list[FootprintRow]) -> float:
    """The six loops' code over the roll-rate PID's alone."""
    by_name = {row.firmware: row for row in rows}
    return by_name[QUADCOPTER_SIX].code / by_name[QUADCOPTER_ALONE].code


def quadcopter_cell(rows: list[FootprintRow], times: str = "x") -> str:
    ratio = quadcopter_ratio(rows)
    met = "met" if ratio <= QUADCOPTER_BUDGET else "not met"
    return f"{ratio:.2f}{times} the roll-rate PID alone (budget {QUADCOPTER_BUDGET}{times}, reported: {met})"


def footprint_report() -> tuple[list[FootprintRow], str]:
    """Every firmware of :func:`firmwares` measured, written to footprint.json, and as a text table."""
    rows = [measure(name, configs) for name, configs in firmwares().items()]
    path = reports.write_json("footprint.json", rows)
    table = reports.text_table(
        ["firmware", "controllers", "layouts", "avrpid code", "in separate builds", "avrpid data", "states"],
        [[row.firmware, str(row.controllers), str(row.layouts), str(row.code), str(row.separately),
          str(row.library_data), str(row.states)] for row in rows])
    return rows, (f"several controllers, {TARGET.label}: avrpid's flash bytes in a program calling every function "
                  f"of every controller, and in one build per controller, summed; RAM bytes\n{table}\n"
                  f"quadcopter's six loops: {quadcopter_cell(rows)}\n-> {path}")


#: The relay autotuner's row: pid_autotune.c, beyond the gains-to-parameters function it hands its gains to.
AUTOTUNE_FLOOR = "relay autotuner: pid_autotune_* beyond pid_params_from_gains"


@dataclass(frozen=True)
class FlashFloor:
    """A firmware that calls some of one controller's functions, and the flash avrpid may add to it."""

    firmware: str
    config: Path
    calls: tuple[str, ...]  # the functions, by their plain names without pid_
    budget: int
    gated: bool  # False: reported beside the measurement (met or NOT met), not enforced
    #: What the flash is counted against: the program calling these (None: the program without avrpid).
    baseline: tuple[str, ...] | None = None


#: What a firmware links for the functions it calls, libgcc's helpers, avr-libc's start-up and the
#: parameters' initial values included, against the same program without avrpid: ATmega328P -Os with
#: -ffunction-sections and --gc-sections.
FLASH_FLOORS = (
    FlashFloor("budget configuration: init + step", DEFAULT_CONFIG, ("init", "step"), 700, False),
    FlashFloor("budget configuration: + manual mode and gain changes", DEFAULT_CONFIG,
               ("init", "step", "set_manual", "set_automatic", "set_params"), 1000, False),
    FlashFloor("filtered PID: init + step + reset_integrator", FILTERED, ("init", "step", "reset_integrator"),
               1200, False),
    FlashFloor("Arduino general controller: pid_params_from_gains beyond init + step", GENERAL,
               ("init", "step", "params_from_gains"), 1500, False, ("init", "step")),
    FlashFloor(AUTOTUNE_FLOOR, GENERAL, ("init", "step", "params_from_gains", "autotune"), 1536, False,
               ("init", "step", "params_from_gains")),
)


@dataclass(frozen=True)
class FloorRow:
    firmware: str
    calls: str
    flash: int  # bytes avrpid adds to the program's flash (text + data)
    budget: int
    gated: bool

    @property
    def met(self) -> bool:
        return self.flash <= self.budget


def floor_program(calls: tuple[str, ...] | None) -> str:
    """C that calls ``calls`` of the configuration's one controller, or, for None, the same program without
    avrpid: the volatile input and output are the program's own."""
    lines = ["#include <stdint.h>", "", "volatile int16_t program_input;", "volatile int16_t program_output;"]
    if calls is None:
        return "\n".join([*lines, "", "int main(void)", "{", "    for (;;) {",
                          "        program_output = program_input;", "    }", "}", ""])
    body = {
        "init": "    pid_init(&program_state, &program_params);",
        "step": "        program_output = pid_step(&program_state, program_input, program_input);",
        "set_manual": "            pid_set_manual(&program_state, program_output);",
        "set_automatic": "            pid_set_automatic(&program_state);",
        "set_params": "            pid_set_params(&program_state, &program_params);",
        "reset_integrator": "            pid_reset_integrator(&program_state);",
        # Gains the program never sets, so the call cannot be folded away.
        "params_from_gains": "            if (pid_params_from_gains(&program_new_params, &program_gains) == PID_OK) {\n"
                             "                pid_init(&program_state, &program_new_params);\n            }",
        # Every autotuner call a tuning firmware makes, on an experiment the program cannot fold either.
        "autotune": "            if (pid_autotune_start(&program_tuner, &program_experiment, program_input) == 0) {\n"
                    "                program_output = pid_autotune_step(&program_tuner, program_input);\n"
                    "            }\n"
                    "            if (pid_autotune_gains(&program_tuner, PID_AUTOTUNE_RULE_ZN_PID, &program_gains) == "
                    "PID_AUTOTUNE_DONE) {\n"
                    "                program_output = (int16_t)pid_autotune_report(&program_tuner, program_line);\n"
                    "            }",
    }
    occasional = [body[call] for call in calls if call not in ("init", "step")]
    return "\n".join([
        '#include "pid.h"', *(['#include "pid_autotune.h"'] if "autotune" in calls else []), *lines[1:],
        "static pid_state_t program_state;",
        "static const pid_params_t program_params = PID_PARAMS_INIT;",
        *(["static pid_gains_t program_gains;", "static pid_params_t program_new_params;"]
          if "params_from_gains" in calls else []),
        *(["pid_autotune_config_t program_experiment;", "pid_autotune_t program_tuner;",
           "char program_line[PID_AUTOTUNE_REPORT_MAX + 1];"] if "autotune" in calls else []),
        "", "int main(void)", "{", body["init"],
        "    for (;;) {", body["step"], *(["        if (program_input == 1) {", *occasional, "        }"]
                                         if occasional else []), "    }", "}", ""])


def measure_floor(floor: FlashFloor, target: Target = TARGET) -> FloorRow:
    directory = floor_elf(floor, target).parent
    configs = (config_module.load(floor.config),)
    derived = factors.derive_all(configs)
    header.write_if_changed(directory / "pid_config.h", header.render(derived, floor.config.name),
                            create_directory=True)
    flash = {}
    for name, calls in (("calls", floor.calls), ("bare", floor.baseline)):
        source = directory / f"program_{name}.c"
        header.write_if_changed(source, floor_program(calls), create_directory=True)
        sources = [*AVR_LIBRARY_SOURCES, *([AUTOTUNE_SOURCE] if "autotune" in (calls or ()) else []), source] \
            if calls is not None else [source]
        elf = avrbuild.compile_elf(sources, source.with_suffix(".elf"), target, [directory])
        flash[name] = avrbuild.section_sizes(elf).flash
    return FloorRow(floor.firmware, ", ".join(f"pid_{call}" for call in floor.calls), flash["calls"] - flash["bare"],
                    floor.budget, floor.gated)


def floor_elf(floor: FlashFloor, target: Target = TARGET) -> Path:
    """The program of ``floor`` that calls avrpid, as measure_floor built it."""
    return BUILD / "reports" / "floor" / _slug(f"{floor.firmware} {target.slug}") / "program_calls.elf"


def floor_report() -> tuple[list[FloorRow], str]:
    """Every flash floor measured, written to floor.json, and as a text table."""
    rows = [measure_floor(floor) for floor in FLASH_FLOORS]
    path = reports.write_json("floor.json", rows)
    table = reports.text_table(["firmware", "calls", "flash added", "budget"],
                               [[row.firmware, row.calls, str(row.flash), floor_budget_cell(row)] for row in rows])
    return rows, (f"flash floor, {TARGET.label} with --gc-sections: what a program calling these functions links "
                  f"beyond the same program without avrpid, bytes\n{table}\n-> {path}")


def floor_budget_cell(row: FloorRow) -> str:
    return f"<= {row.budget} {'met' if row.met else 'NOT met'}" + ("" if row.gated else " (reported)")


def floor_failures(rows: list[FloorRow]) -> list[str]:
    return [f"{row.firmware}: {row.flash} bytes > budget {row.budget}" for row in rows if row.gated and not row.met]
