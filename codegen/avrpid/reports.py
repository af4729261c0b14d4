"""Size and cycle reports: avr-size, the disassembly, and exact simavr counts."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from . import avrbuild, model, simavr, vectors
from .avrbuild import REPORT_TARGETS, Target
from .paths import REPORTS


@dataclass(frozen=True)
class Anchor:
    """AVR221's pid_Controller as measured on this toolchain (shared/ANCHORS.md)."""

    bytes_alone: int
    bytes_with_helpers: int
    cycles_min: int
    cycles_max: int


#: Keyed by Target.flags: AVR221 has one C path, compared with each of ours at the same flags.
AVR221: dict[str, Anchor] = {
    "atmega328p -Os": Anchor(342, 530, 766, 883),
    "atmega328p -O2": Anchor(368, 426, 198, 288),
    "attiny85 -Os": Anchor(0, 0, 834, 1321),  # ANCHORS.md gives no ATtiny85 byte counts
}


@dataclass(frozen=True)
class CycleRow:
    target: str
    flags: str
    calls: int
    minimum: int
    maximum: int
    mean: float
    bit_exact: bool  # every output equalled avrpid.model's


@dataclass(frozen=True)
class SizeRow:
    target: str
    flags: str
    pid_step: int
    with_helpers: int
    helpers: dict[str, int]
    state_ram: int  # bytes of one pid_state_t (it holds its own copy of pid_params_t)


def is_gated(target: str) -> bool:
    """Whether a build must be no slower than AVR221 at the same flags.

    All are, except the portable C at -O2 (reported only): on ATmega328P the
    shipped pid_step is the assembly kernel, and cores without MUL run the C at -Os.
    """
    return not target.endswith("-O2 portable C")


def budget_failures(rows: list[CycleRow]) -> list[str]:
    """Why the cycle report fails its gate: a build that is not bit-exact, or slower than AVR221."""
    failures = [f"{row.target}: outputs differ from avrpid.model" for row in rows if not row.bit_exact]
    failures += [f"{row.target}: max {row.maximum} > AVR221's {AVR221[row.flags].cycles_max}"
                 for row in rows if is_gated(row.target) and row.maximum > AVR221[row.flags].cycles_max]
    return failures


def measure_cycles(target: Target) -> CycleRow:
    runner = simavr.VectorRunner(target)
    bit_exact = True
    for gain_set, samples in vectors.cycle_workload():
        bit_exact &= runner.run(gain_set.params, samples) == model.run(gain_set.params, samples)
    cycles = runner.take_cycles()
    return CycleRow(target.label, target.flags, cycles.calls, cycles.minimum, cycles.maximum,
                    round(cycles.mean, 1), bit_exact)


def measure_size(target: Target) -> SizeRow:
    elf = avrbuild.vector_runner(target)
    closure = avrbuild.function_closure(elf, "pid_step")
    helpers = {name: size for name, size in sorted(closure.items()) if name != "pid_step"}
    # The vector runner's one controller is a static pid_state_t: its symbol size is the type's.
    state_ram = avrbuild.symbols(elf)["controller"].size
    return SizeRow(target.label, target.flags, closure["pid_step"], sum(closure.values()), helpers, state_ram)


def _write_json(name: str, rows: list) -> Path:
    REPORTS.mkdir(parents=True, exist_ok=True)
    path = REPORTS / name
    path.write_text(json.dumps([asdict(row) for row in rows], indent=2) + "\n")
    return path


def _table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(cell) for cell in column) for column in zip(header, *rows)]
    lines = [header, ["-" * width for width in widths], *rows]
    return "\n".join("  ".join(cell.rjust(width) for cell, width in zip(line, widths)) for line in lines)


def cycle_report() -> tuple[list[CycleRow], str]:
    rows = [measure_cycles(target) for target in REPORT_TARGETS]
    path = _write_json("cycles.json", rows)
    table = _table(
        ["target", "calls", "min", "max", "mean", "bit-exact", "AVR221 min-max"],
        [[row.target, str(row.calls), str(row.minimum), str(row.maximum), f"{row.mean:.1f}",
          "yes" if row.bit_exact else "NO", f"{AVR221[row.flags].cycles_min}-{AVR221[row.flags].cycles_max}"]
         for row in rows],
    )
    return rows, f"pid_step cycles per call (simavr, first instruction through ret)\n{table}\n-> {path}"


def size_report(demo_elf: Path) -> tuple[list[SizeRow], str]:
    rows = [measure_size(target) for target in REPORT_TARGETS]
    path = _write_json("size.json", rows)
    sections = avrbuild.section_sizes(demo_elf)
    table = _table(
        ["target", "pid_step", "+ helpers", "helpers", "RAM/controller", "AVR221 (+ helpers)"],
        [[row.target, str(row.pid_step), str(row.with_helpers), " ".join(row.helpers) or "-", str(row.state_ram),
          f"{AVR221[row.flags].bytes_alone} ({AVR221[row.flags].bytes_with_helpers})"
          if AVR221[row.flags].bytes_alone else "-"]
         for row in rows],
    )
    return rows, (
        f"demo firmware {demo_elf.name}: flash {sections.flash} bytes "
        f"(text {sections.text}, data {sections.data}), RAM {sections.ram} bytes (data + bss)\n"
        f"pid_step bytes\n{table}\n-> {path}"
    )
