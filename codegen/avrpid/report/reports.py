"""Size and cycle reports: avr-size, the disassembly, and exact simavr counts, against the cycle and byte budgets."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from avrpid import model
from avrpid.gen import config as config_module
from avrpid.gen import factors
from avrpid.gen import header as header_module
from avrpid.sim import vectors
from avrpid.targets import avrbuild, simavr
from avrpid.targets.avrbuild import REPORT_TARGETS, Target
from avrpid.targets.paths import BUILD, DEFAULT_CONFIG, FIRMWARE, REPORTS


@dataclass(frozen=True)
class Anchor:
    """A peer controller's step function as measured on this toolchain (avr-gcc 5.4.0, simavr 1.6): cycles
    from its first instruction through its ret, bytes of the function alone and with its libgcc helpers."""

    bytes_alone: int
    bytes_with_helpers: int
    cycles_min: int
    cycles_max: int


#: The controllers avrpid is compared with, each keyed by Target.flags: one C path each, compared with
#: each of ours at the same flags.
PEERS: dict[str, dict[str, Anchor]] = {
    "AVR221 `pid_Controller`": {
        "atmega328p -Os": Anchor(342, 530, 766, 883),
        "atmega328p -O2": Anchor(368, 426, 198, 288),
        "attiny85 -Os": Anchor(0, 0, 834, 1321),  # no ATtiny85 byte counts were measured
    },
    "FastPID `step`": {
        "atmega328p -Os": Anchor(998, 1324, 520, 1242),
        "atmega328p -O2": Anchor(1100, 1426, 516, 1300),
    },
    "Arduino PID_v1 `Compute` (float)": {
        "atmega328p -Os": Anchor(718, 1426, 1323, 1755),
        "atmega328p -O2": Anchor(804, 1512, 1347, 1808),
    },
    # An integer PID for the Uno with a first-order D filter and back-calculation (LOW_FILTERING), on
    # 2000 random steps at 100 Hz; its libgcc helpers were not measured apart (0: not shown).
    "kostasKar ArduinoPID `CorePID::compute`": {
        "atmega328p -Os": Anchor(1006, 0, 999, 1190),
        "atmega328p -O2": Anchor(978, 0, 999, 1191),
        "attiny85 -Os": Anchor(0, 0, 1059, 2416),
    },
}
AVR221 = PEERS["AVR221 `pid_Controller`"]


@dataclass(frozen=True)
class ReportConfig:
    """A configuration the reports measure, and the builds they measure it on."""

    name: str
    path: Path
    targets: tuple[Target, ...]


#: The budget configuration (PID, output limits, clamping anti-windup: the shipped example) on
#: every report target; the same loop with every feature on, and as a plain PI, on the 328P at -Os.
REPORT_CONFIGS = (
    ReportConfig("PID + limits + clamping", DEFAULT_CONFIG, REPORT_TARGETS),
    ReportConfig("every feature", FIRMWARE / "config" / "all_features.toml", (Target("atmega328p", "-Os"),)),
    ReportConfig("PI", FIRMWARE / "config" / "pi.toml", (Target("atmega328p", "-Os"),)),
    ReportConfig("PI, 64-bit integral", FIRMWARE / "config" / "slow_integral.toml",
                 (Target("atmega328p", "-Os"), Target("attiny85", "-Os"))),
    ReportConfig("PID + filter + clamping", FIRMWARE / "config" / "pid_filter.toml",
                 (Target("atmega328p", "-Os"), Target("attiny85", "-Os"))),
    ReportConfig("filtered PID, 64-bit integral", FIRMWARE / "config" / "filtered.toml",
                 (Target("atmega328p", "-Os"), Target("attiny85", "-Os"))),
    ReportConfig("Arduino general controller", FIRMWARE / "arduino" / "general.toml", (Target("atmega328p", "-Os"),)),
)


@dataclass(frozen=True)
class CycleBudget:
    configuration: str
    target: str  # Target.label
    maximum: int
    gated: bool  # False: reported beside the measurement (met or NOT met), not enforced


#: The cycle budgets, worst case over the cycle workload. Gated: the shipped paths, the
#: kernel on the 328P at both flags and on the ATtiny85 (without MUL), for the budget configuration
#: and for a PI whose integral needs more than 32 bits. Reported, not gated: the portable C on the
#: 328P, which misses its 350, and the C of every feature and of a filtered PID, which miss theirs. Gated besides:
#: bit-exactness, kernel coverage, every build of the budget configuration beating AVR221's worst
#: case at the same flags, and the byte budget below.
CYCLE_BUDGETS = (
    CycleBudget("PID + limits + clamping", "atmega328p -Os asm kernel", 200, True),
    CycleBudget("PID + limits + clamping", "atmega328p -O2 asm kernel", 200, True),
    CycleBudget("PID + limits + clamping", "atmega328p -Os portable C", 350, False),
    CycleBudget("PID + limits + clamping", "atmega328p -O2 portable C", 350, False),
    CycleBudget("PID + limits + clamping", "attiny85 -Os asm kernel (no MUL)", 700, True),
    CycleBudget("every feature", "atmega328p -Os asm kernel", 340, False),
    # A derivative filter with clamping: 260 on the 328P and 1000 on the ATtiny85, each 40 and 150 more
    # with the 64-bit integral the second loop needs.
    CycleBudget("PID + filter + clamping", "atmega328p -Os asm kernel", 260, False),
    CycleBudget("PID + filter + clamping", "attiny85 -Os asm kernel (no MUL)", 1000, False),
    CycleBudget("filtered PID, 64-bit integral", "atmega328p -Os asm kernel", 300, False),
    CycleBudget("filtered PID, 64-bit integral", "attiny85 -Os asm kernel (no MUL)", 1150, False),
    CycleBudget("PI, 64-bit integral", "atmega328p -Os asm kernel", 240, True),
    CycleBudget("PI, 64-bit integral", "attiny85 -Os asm kernel (no MUL)", 900, True),
    # What a sketch gets with #include <avrpid.h> alone: weights, filter, clamping, the 64-bit integral,
    # run-time scaling.
    CycleBudget("Arduino general controller", "atmega328p -Os asm kernel", 340, False),
)
#: pid_step plus the libgcc helpers it pulls in, ATmega328P -Os, for the budget configuration.
SIZE_BUDGET = 420


def cycle_budget(configuration: str, target: str) -> CycleBudget | None:
    return next((budget for budget in CYCLE_BUDGETS
                 if (budget.configuration, budget.target) == (configuration, target)), None)


@dataclass(frozen=True)
class CycleRow:
    configuration: str
    target: str
    flags: str
    path: str  # what ran: "asm kernel" or "C", as the layout and the core decide
    calls: int
    minimum: int
    maximum: int
    mean: float
    bit_exact: bool  # every output equalled avrpid.model's
    # The kernel only (None for the C): whether the workload ran all of it and took every branch
    # both ways, and the longest path through it in cycles (None where it loops: no MUL).
    kernel_covered: bool | None = None
    kernel_bound: int | None = None


@dataclass(frozen=True)
class SizeRow:
    configuration: str
    target: str
    flags: str
    pid_step: int
    with_helpers: int
    helpers: dict[str, int]
    special_step: int  # pid_step_special and what only it pulls in: manual mode and gain changes, in C
    state_ram: int  # bytes of one pid_state_t (it holds its own copy of pid_params_t)
    params_ram: int  # bytes of one pid_params_t


def config_header(config: ReportConfig) -> Path:
    """The report configuration's pid_config.h, generated under build/reports."""
    output = BUILD / "reports" / "config" / config.path.stem / "pid_config.h"
    # Coarse factors are accepted: what is measured is the arithmetic's shape, which some layouts under
    # test reach only with a coarse factor.
    derived = factors.derive(config_module.load(config.path), allow_coarse=True)
    text = header_module.render(derived, config.path.read_text(encoding="utf-8"))
    header_module.write_if_changed(output, text, create_directory=True)
    return output


def _path(target: Target, layout: model.Layout) -> str:
    if not target.portable_c and layout.runs_assembly_kernel:
        return "asm kernel"
    return "C"


def beats_avr221(row: CycleRow) -> bool | None:
    """Whether a build of the budget configuration is faster than AVR221's worst case at the same flags;
    None where that is not required: other configurations, and the portable C at -O2, which gcc cannot
    bring below AVR221's 288 there (on the 328P the shipped pid_step is the assembly kernel)."""
    if row.configuration != REPORT_CONFIGS[0].name or row.target.endswith("-O2 portable C"):
        return None
    return row.maximum < AVR221[row.flags].cycles_max


def budget_failures(rows: list[CycleRow]) -> list[str]:
    """Why the cycle report fails its gate: a build that is not bit-exact, a kernel the workload does
    not cover, a build of the budget configuration not faster than AVR221 at the same flags, or a
    gated budget exceeded by the workload's worst case or by the kernel's longest path."""
    failures = [f"{row.configuration}, {row.target}: outputs differ from avrpid.model"
                for row in rows if not row.bit_exact]
    failures += [f"{row.configuration}, {row.target}: the workload leaves part of the kernel unrun or a branch "
                 f"one way, so its worst case is not the kernel's" for row in rows if row.kernel_covered is False]
    for row in rows:
        if beats_avr221(row) is False:
            failures.append(f"{row.configuration}, {row.target}: max {row.maximum} >= AVR221's "
                            f"{AVR221[row.flags].cycles_max}")
        budget = cycle_budget(row.configuration, row.target)
        if budget and budget.gated and row.maximum > budget.maximum:
            failures.append(f"{row.configuration}, {row.target}: max {row.maximum} > budget {budget.maximum}")
        # The bound covers every input, not only the workload's: where there is one, it must meet it too.
        if budget and budget.gated and row.kernel_bound is not None and row.kernel_bound > budget.maximum:
            failures.append(f"{row.configuration}, {row.target}: longest path {row.kernel_bound} > budget "
                            f"{budget.maximum}")
    return failures


def size_failures(rows: list[SizeRow]) -> list[str]:
    return [f"{row.configuration}, {row.target}: pid_step + helpers {row.with_helpers} > budget {SIZE_BUDGET}"
            for row in rows if (row.configuration, row.target) == (REPORT_CONFIGS[0].name, REPORT_TARGETS[0].label)
            and row.with_helpers > SIZE_BUDGET]


_CONDITIONAL = ("br", "sbrc", "sbrs", "sbic", "sbis", "cpse")


class _Loop(Exception):
    pass


@dataclass(frozen=True)
class KernelPaths:
    """What a run covered of pid_step's instructions, and the longest path through them."""

    unexecuted: list[str]  # instructions that never ran
    one_way: list[str]  # conditional instructions that went only one way
    bound: int | None  # cycles of the longest path from the entry to ret; None if the code loops

    @property
    def covered(self) -> bool:
        return not self.unexecuted and not self.one_way


def kernel_paths(runner: simavr.VectorRunner) -> KernelPaths:
    """Coverage and longest path from the successors ``runner`` logged for pid_step.

    Once every instruction has run and every conditional one has gone both ways, the logged
    edges are the whole control-flow graph, and each edge's cycles are fixed (AVR timing
    depends on the path, not on data), so the longest path is a bound on every call. It may
    combine branch outcomes that no input produces together, so it can exceed the workload's
    maximum. The hand-over to pid_step_special is not part of the automatic step: only paths
    that end in pid_step's own ret count.
    """
    successors = runner.successors()
    code = avrbuild.instructions(runner.elf, runner.step_function)
    text = {instruction.address: instruction.text for instruction in code}
    unexecuted = [instruction.text for instruction in code if instruction.address not in successors]
    one_way = [instruction.text for instruction in code
               if instruction.text.startswith(_CONDITIONAL) and len(successors.get(instruction.address, {})) != 2]
    longest: dict[int, int | None] = {}
    visiting: set[int] = set()

    def longest_from(address: int) -> int | None:
        """Cycles from address to ret on the longest path; None if no ret is reachable; raises on a loop."""
        if address in visiting:
            raise _Loop
        if address not in longest:
            visiting.add(address)
            candidates = []
            for following, cycles in successors.get(address, {}).items():
                if following in text:
                    rest = longest_from(following)
                    if rest is not None:
                        candidates.append(cycles + rest)
                elif text[address].startswith("ret"):
                    candidates.append(cycles)
            visiting.discard(address)
            longest[address] = max(candidates, default=None)
        return longest[address]

    try:
        bound = longest_from(code[0].address)
    except _Loop:
        bound = None
    return KernelPaths(unexecuted, one_way, bound)


def measure_cycles(config: ReportConfig, target: Target) -> CycleRow:
    runner = simavr.VectorRunner(target, config_header(config))
    kernel = _path(target, runner.layout) == "asm kernel"
    if kernel:
        runner.log_successors(runner.step_function)
    bit_exact = True
    for gain_set, samples in vectors.cycle_workload():
        bit_exact &= runner.run(gain_set.params, samples) == model.run(runner.layout, gain_set.params, samples)
    cycles = runner.take_cycles()
    paths = None
    if kernel:
        # One manual step after the timing: it runs the hand-over to C, which the workload does not.
        runner.set_manual(0)
        runner.steps([(0, 0)])
        paths = kernel_paths(runner)
    return CycleRow(config.name, target.label, target.flags, _path(target, runner.layout), cycles.calls,
                    cycles.minimum, cycles.maximum, round(cycles.mean, 1), bit_exact,
                    paths.covered if paths else None, paths.bound if paths else None)


def measure_size(config: ReportConfig, target: Target) -> SizeRow:
    header_path = config_header(config)
    elf = avrbuild.vector_runner(target, header_path)
    # The hand-over to C for manual mode and gain changes is not part of the automatic step; it is counted apart.
    closure = avrbuild.function_closure(elf, "pid_step_l0", exclude={"pid_step_special_l0"})
    special = avrbuild.function_closure(elf, "pid_step_special_l0")
    # The C step's work is its automatic step, which pid_step() jumps to past the hand-over: both are the step.
    own = ("pid_step_l0", "pid_automatic_step_l0")
    helpers = {name: size for name, size in sorted(closure.items()) if name not in own}
    symbols = avrbuild.symbols(elf)
    # The vector runner holds a static pid_state_t per controller: the array's size over their count.
    return SizeRow(config.name, target.label, target.flags, sum(closure.get(name, 0) for name in own),
                   sum(closure.values()), helpers,
                   sum(size for name, size in special.items() if name not in closure),
                   symbols["controllers"].size // header_module.controller_count(header_path),
                   symbols["runner_params"].size)


def write_json(name: str, rows: list) -> Path:
    REPORTS.mkdir(parents=True, exist_ok=True)
    path = REPORTS / name
    path.write_text(json.dumps([asdict(row) for row in rows], indent=2) + "\n")
    return path


def text_table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(cell) for cell in column) for column in zip(header, *rows)]
    lines = [header, ["-" * width for width in widths], *rows]
    return "\n".join("  ".join(cell.rjust(width) for cell, width in zip(line, widths)) for line in lines)


def budget_cell(row: CycleRow) -> str:
    budget = cycle_budget(row.configuration, row.target)
    if budget is None:
        return "-"
    met = "met" if row.maximum <= budget.maximum else "NOT met"
    return f"<= {budget.maximum} {met}" + ("" if budget.gated else " (reported)")


def bound_cell(row: CycleRow, missing: str = "-", uncovered: str = "uncovered", loops: str = "loops") -> str:
    """The kernel's longest path; ``loops`` where it has no static bound, ``missing`` for the C."""
    if row.kernel_covered is None:
        return missing
    if not row.kernel_covered:
        return uncovered
    return str(row.kernel_bound) if row.kernel_bound is not None else loops


def bytes_cell(alone: int, with_helpers: int, missing: str = "-") -> str:
    """A function's bytes alone and, in brackets, with its helpers (where those were measured); ``missing``
    where none were."""
    if not alone:
        return missing
    return f"{alone} ({with_helpers})" if with_helpers else str(alone)


def cycle_report() -> tuple[list[CycleRow], str]:
    rows = [measure_cycles(config, target) for config in REPORT_CONFIGS for target in config.targets]
    path = write_json("cycles.json", rows)
    def peer_cell(figures: dict[str, Anchor], flags: str) -> str:
        anchor = figures.get(flags)
        return f"{anchor.cycles_min}-{anchor.cycles_max}" if anchor else "-"

    table = text_table(
        ["configuration", "target", "runs", "calls", "min", "max", "mean", "bound", "bit-exact", "budget",
         *(f"{name.split(' `')[0]} min-max" for name in PEERS)],
        [[row.configuration, row.target, row.path, str(row.calls), str(row.minimum), str(row.maximum),
          f"{row.mean:.1f}", bound_cell(row), "yes" if row.bit_exact else "NO", budget_cell(row),
          *(peer_cell(figures, row.flags) for figures in PEERS.values())]
         for row in rows],
    )
    return rows, (f"pid_step cycles per call (simavr, first instruction through ret; bound: the kernel's longest "
                  f"path, every instruction run and every branch taken both ways)\n{table}\n-> {path}")


def size_report(demo_elf: Path) -> tuple[list[SizeRow], str]:
    rows = [measure_size(config, target) for config in REPORT_CONFIGS for target in config.targets]
    path = write_json("size.json", rows)
    sections = avrbuild.section_sizes(demo_elf)
    def peer_cell(figures: dict[str, Anchor], flags: str) -> str:
        anchor = figures.get(flags)
        return bytes_cell(anchor.bytes_alone, anchor.bytes_with_helpers) if anchor else "-"

    table = text_table(
        ["configuration", "target", "pid_step", "+ helpers", "helpers", "special step", "RAM state+params",
         *(f"{name.split(' `')[0]} (+ helpers)" for name in PEERS)],
        [[row.configuration, row.target, str(row.pid_step), str(row.with_helpers), " ".join(row.helpers) or "-",
          str(row.special_step), f"{row.state_ram}+{row.params_ram}",
          *(peer_cell(figures, row.flags) for figures in PEERS.values())]
         for row in rows],
    )
    return rows, (
        f"demo firmware {demo_elf.name}: flash {sections.flash} bytes "
        f"(text {sections.text}, data {sections.data}), RAM {sections.ram} bytes (data + bss)\n"
        f"pid_step bytes (budget {SIZE_BUDGET} with helpers)\n{table}\n-> {path}"
    )
