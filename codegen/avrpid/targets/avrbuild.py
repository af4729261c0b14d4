"""Build AVR ELF files with avr-gcc and read sizes and symbols back with binutils."""

from __future__ import annotations

import hashlib
import math
import re
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from pathlib import Path

from avrpid.targets import toolchain
from avrpid.targets.paths import AUTOTUNE_SOURCE, AVR_LIBRARY_SOURCES, BUILD, FIRMWARE, INCLUDE

AVR_FLAGS = (
    "-std=c99", "-Wall", "-Wextra", "-Wconversion", "-Werror",
    "-ffunction-sections", "-fdata-sections", "-Wl,--gc-sections",
)


class BuildError(RuntimeError):
    pass


MUL_MCUS = {"atmega328p"}  # cores with a hardware multiplier; pid_step_avr.S runs on these and on the rest


@dataclass(frozen=True)
class Target:
    mcu: str
    optimisation: str  # an avr-gcc -O flag, e.g. "-Os"
    f_cpu: int = 16_000_000
    portable_c: bool = False  # build the C pid_step even where the assembly kernel exists

    @property
    def flags(self) -> str:
        """The build as AVR221's figures name it: MCU and optimisation."""
        return f"{self.mcu} {self.optimisation}"

    @property
    def path(self) -> str:
        path = "portable C" if self.portable_c else "asm kernel"
        return path if self.mcu in MUL_MCUS else f"{path} (no MUL)"

    @property
    def label(self) -> str:
        return f"{self.flags} {self.path}"

    @property
    def slug(self) -> str:
        return f"{self.mcu}{self.optimisation.replace('-', '_')}{'_c' if self.portable_c else ''}"


#: The builds every report covers: AVR221's reference part at both flags and a part without MUL,
#: each with the assembly kernel and with the portable C.
REPORT_TARGETS = (
    Target("atmega328p", "-Os"),
    Target("atmega328p", "-O2"),
    Target("atmega328p", "-Os", portable_c=True),
    Target("atmega328p", "-O2", portable_c=True),
    Target("attiny85", "-Os"),
    Target("attiny85", "-Os", portable_c=True),
)


def _run(command: Sequence[str]) -> str:
    toolchain.require()
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise BuildError(f"{' '.join(command)}\n{result.stderr.strip()}")
    return result.stdout


def compile_elf(sources: Sequence[Path], output: Path, target: Target,
                include_dirs: Sequence[Path] = (), defines: Sequence[str] = ()) -> Path:
    output.parent.mkdir(parents=True, exist_ok=True)
    _run([
        "avr-gcc", f"-mmcu={target.mcu}", f"-DF_CPU={target.f_cpu}UL", target.optimisation, *AVR_FLAGS,
        *(["-DPID_PORTABLE_C"] if target.portable_c else []), *(f"-D{define}" for define in defines),
        *(f"-I{path}" for path in (INCLUDE, *include_dirs)),
        *map(str, sources), "-o", str(output),
    ])
    return output


TIMER0_PRESCALERS = (1, 8, 64, 256, 1024)
#: The demo firmwares' board: Timer0, ADC, PWM and USART0 of the ATmega328P.
BOARD_SOURCE = FIRMWARE / "board" / "board.c"
#: Below this many CPU cycles between timer interrupts the demo app would spend its time in the ISR.
MIN_TIMER_INTERRUPT_CYCLES = 1000
#: The demo's sample period may miss the configured one by this much before the build refuses it.
DEMO_PERIOD_TOLERANCE = 0.01


@dataclass(frozen=True)
class DemoTimer:
    """Timer0 CTC settings that make the demo app's sample flag tick every T."""

    prescaler: int
    compare: int  # OCR0A; the timer period is compare + 1 counts
    interrupts_per_sample: int
    achieved_period: float  # seconds

    def relative_error(self, wanted: float) -> float:
        return (self.achieved_period - wanted) / wanted

    @property
    def defines(self) -> tuple[str, ...]:
        return (f"PID_DEMO_TIMER0_PRESCALER={self.prescaler}", f"PID_DEMO_TIMER0_COMPARE={self.compare}",
                f"PID_DEMO_INTERRUPTS_PER_SAMPLE={self.interrupts_per_sample}U")


def demo_timer(period: float, f_cpu: int) -> DemoTimer:
    """Timer0 CTC settings for a flag every ``period`` seconds, closest first; BuildError if none is close."""
    best: DemoTimer | None = None
    for prescaler in TIMER0_PRESCALERS:
        for counts in range(1, 257):
            cycles_per_interrupt = prescaler * counts
            if cycles_per_interrupt < MIN_TIMER_INTERRUPT_CYCLES:
                continue
            per_sample = math.floor(period * f_cpu / cycles_per_interrupt + 0.5)
            if not 1 <= per_sample <= 0xFFFF:
                continue
            candidate = DemoTimer(prescaler, counts - 1, per_sample, per_sample * cycles_per_interrupt / f_cpu)
            # Prefer accuracy, then fewer interrupts per sample.
            key = (abs(candidate.achieved_period - period), per_sample)
            if best is None or key < (abs(best.achieved_period - period), best.interrupts_per_sample):
                best = candidate
    if best is None or abs(best.relative_error(period)) > DEMO_PERIOD_TOLERANCE:
        raise BuildError(f"pid.sample_period: the demo app cannot time {period:g} s with Timer0 at f_cpu = "
                         f"{f_cpu} Hz; use {MIN_TIMER_INTERRUPT_CYCLES / f_cpu:g} s to "
                         f"{1024 * 256 * 0xFFFF / f_cpu:g} s, or another [target] f_cpu")
    return best


def sample_period(config_header: Path) -> float:
    """The demo's timer period for a generated pid_config.h, in seconds: its controller's sample period,
    or for a cascade the fastest (the inner loop's)."""
    found = re.findall(r"^#define PID_(?:[A-Z0-9_]+_)?SAMPLE_PERIOD_US\s+(\d+)UL",
                       config_header.read_text(encoding="utf-8"), re.MULTILINE)
    if not found:
        raise BuildError(f"{config_header}: no PID_SAMPLE_PERIOD_US; regenerate it with avrpid gen")
    return min(int(microseconds) for microseconds in found) * 1e-6


def demo_app(config_header: Path, target: Target, output: Path | None = None) -> Path:
    """The demo application (firmware/app) built against ``config_header``, timed for its sample period."""
    output = output or BUILD / "app" / f"avrpid_demo_{target.slug}.elf"
    timer = demo_timer(sample_period(config_header), target.f_cpu)
    return compile_elf([*AVR_LIBRARY_SOURCES, *sorted((FIRMWARE / "app").glob("*.c")), BOARD_SOURCE],
                       output, target, [config_header.parent, BOARD_SOURCE.parent], timer.defines)


def autotune_demo(config_header: Path, target: Target, output: Path, defines: Sequence[str]) -> Path:
    """The autotuning demo (firmware/autotune_demo) built against ``config_header``, with the experiment,
    the rule and the controller's structure as ``defines`` (PID_DEMO_AUTOTUNE_INIT and the rest)."""
    timer = demo_timer(sample_period(config_header), target.f_cpu)
    return compile_elf([*AVR_LIBRARY_SOURCES, AUTOTUNE_SOURCE, FIRMWARE / "autotune_demo" / "main.c", BOARD_SOURCE],
                       output, target, [config_header.parent, BOARD_SOURCE.parent], [*timer.defines, *defines])


def vector_runner(target: Target, config_header: Path, gains: bool = False) -> Path:
    """The simavr test harness (firmware/harness) for ``target``, in the layout of ``config_header``; with
    ``gains``, it also runs pid_params_from_gains(), which an 8 KB part does not hold beside the rest."""
    digest = hashlib.sha256(config_header.read_bytes()).hexdigest()[:10]
    return compile_elf([*AVR_LIBRARY_SOURCES, FIRMWARE / "harness" / "vector_runner.c"],
                       BUILD / "harness" / f"vector_runner_{target.slug}_{digest}{'_gains' if gains else ''}.elf",
                       target, [config_header.resolve().parent], ["RUNNER_WITH_GAINS"] if gains else [])


@dataclass(frozen=True)
class Symbol:
    address: int  # flash byte address, or data address with avr-gcc's 0x800000 offset removed
    size: int  # 0 where the object file gave none
    code: bool = False  # in .text (avr-nm's t or T)


def symbols(elf: Path) -> dict[str, Symbol]:
    table: dict[str, Symbol] = {}
    for line in _run(["avr-nm", "-S", str(elf)]).splitlines():
        fields = line.split()
        if len(fields) in (3, 4):
            address = int(fields[0], 16)
            size = int(fields[1], 16) if len(fields) == 4 else 0
            table[fields[-1]] = Symbol(address - 0x800000 if address >= 0x800000 else address, size,
                                       fields[-2] in ("t", "T"))
    return table


@dataclass(frozen=True)
class SectionSizes:
    text: int
    data: int
    bss: int

    @property
    def flash(self) -> int:
        return self.text + self.data

    @property
    def ram(self) -> int:
        return self.data + self.bss


def section_sizes(elf: Path) -> SectionSizes:
    """avr-size's Berkeley totals."""
    line = _run(["avr-size", "-B", str(elf)]).splitlines()[1]
    text, data, bss = (int(field) for field in line.split()[:3])
    return SectionSizes(text, data, bss)


_LABEL = re.compile(r"^([0-9a-f]+) <([^>]+)>:$")
_INSTRUCTION = re.compile(r"^\s+[0-9a-f]+:\s+(?:[0-9a-f]{2} )+\s*([a-z]+)")
_NO_FALL_THROUGH = {"ret", "reti", "rjmp", "jmp", "ijmp", "eijmp"}
_CALL = re.compile(r"\b(?:r?call|r?jmp)\s+[^;]*;\s*0x[0-9a-f]+ <([^>+]+)>")


@dataclass(frozen=True)
class Instruction:
    address: int  # flash byte address
    size: int  # bytes: 2, or 4 for jmp, call, lds and sts
    text: str  # mnemonic and operands as avr-objdump prints them


def instructions(elf: Path, function: str) -> list[Instruction]:
    """The disassembly of ``function``, from its label to the next one."""
    code: list[Instruction] = []
    inside = False
    for line in _run(["avr-objdump", "-d", str(elf)]).splitlines():
        if label := _LABEL.match(line):
            if inside:
                break
            inside = label.group(2) == function
        elif inside and _INSTRUCTION.match(line):
            address, encoding, text = line.split("\t", 2)
            code.append(Instruction(int(address.strip().rstrip(":"), 16), len(encoding.split()),
                                    " ".join(text.split("\t"))))
    return code


def function_closure(elf: Path, root: str, exclude: frozenset[str] | set[str] = frozenset()) -> dict[str, int]:
    """``root`` and every function it calls or jumps to, transitively, with their byte sizes.

    Sizes come from the disassembly (label to next label), because libgcc's
    assembly helpers carry no symbol sizes; a label whose code runs on into the
    next one pulls that one in too. Functions in ``exclude`` and what only they call are left out.
    """
    listing = _run(["avr-objdump", "-d", str(elf)]).splitlines()
    starts: list[tuple[int, str]] = []
    callees: dict[str, set[str]] = {}
    last_mnemonic: dict[str, str] = {}
    current = None
    for line in listing:
        label = _LABEL.match(line)
        if label:
            current = label.group(2)
            starts.append((int(label.group(1), 16), current))
            callees.setdefault(current, set())
        elif current and (instruction := _INSTRUCTION.match(line)):
            last_mnemonic[current] = instruction.group(1)
            if call := _CALL.search(line):
                callees[current].add(call.group(1))
    # libgcc helpers fall through into the next label (e.g. __mulsi3 into __mulsi3_helper).
    for (_, name), (_, following) in pairwise(starts):
        if last_mnemonic.get(name) not in _NO_FALL_THROUGH:
            callees[name].add(following)
    sizes = {name: following - address
             for (address, name), (following, _) in pairwise(starts)}
    closure: dict[str, int] = {}
    pending = [root]
    while pending:
        name = pending.pop()
        if name in closure or name not in sizes or name in exclude:
            continue
        closure[name] = sizes[name]
        pending.extend(callees.get(name, ()) - {name})
    return closure
