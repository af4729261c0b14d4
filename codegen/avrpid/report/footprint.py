"""What several controllers cost together against each alone: avrpid's flash and RAM in a program that
calls every function of every controller, built with avr-gcc and measured from its symbols."""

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
from avrpid.targets.paths import AVR_LIBRARY_SOURCES, BUILD, FIRMWARE

#: The cascade demo's two loops, and the slow-integral PI, whose 48-bit integral makes a layout of its own.
CASCADE = FIRMWARE / "scenarios" / "cascade" / "motor.toml"
SLOW_INTEGRAL = FIRMWARE / "config" / "slow_integral.toml"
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
    share a layout; and the slow-integral PI alone and beside the inner loop."""
    outer, inner = _controllers(CASCADE, ("outer", "inner"))
    slow = dataclasses.replace(config_module.load(SLOW_INTEGRAL), name="slow")
    zones = [dataclasses.replace(inner, name=f"zone{index}") for index in (1, 2, 3)]
    return {
        "cascade inner loop (PI) alone": [inner],
        "cascade outer loop (P) alone": [outer],
        "cascade: outer + inner": [outer, inner],
        "three PIs of one layout": zones,
        "slow-integral PI (48-bit integral) alone": [slow],
        "slow-integral PI + cascade inner loop": [slow, inner],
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


def footprint_report() -> tuple[list[FootprintRow], str]:
    """Every firmware of :func:`firmwares` measured, written to footprint.json, and as a text table."""
    rows = [measure(name, configs) for name, configs in firmwares().items()]
    path = reports.write_json("footprint.json", rows)
    table = reports.text_table(
        ["firmware", "controllers", "layouts", "avrpid code", "in separate builds", "avrpid data", "states"],
        [[row.firmware, str(row.controllers), str(row.layouts), str(row.code), str(row.separately),
          str(row.library_data), str(row.states)] for row in rows])
    return rows, (f"several controllers, {TARGET.label}: avrpid's flash bytes in a program calling every function "
                  f"of every controller, and in one build per controller, summed; RAM bytes\n{table}\n-> {path}")
