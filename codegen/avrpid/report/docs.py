"""docs/performance.md and README.md's headline table, rendered from the measurements in build/reports/*.json.

:func:`measure` writes the JSON the way ``invoke cycles``, ``invoke size`` and ``invoke pil`` do;
:func:`render` turns it into text and :func:`write` puts that text into the two files. Every number in
them comes from the JSON or from :data:`PEERS`; nothing wall-clock (``invoke bench``) goes in, so the
same code gives the same documents and a test can compare them with the committed ones.
"""

from __future__ import annotations

import json
import math
import re
import sys
import textwrap
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, TextIO

from avrpid.gen import config as config_module
from avrpid.report import footprint, gains, pil_report, reports
from avrpid.report.footprint import FloorRow, FootprintRow
from avrpid.report.gains import GainsRow
from avrpid.report.reports import Anchor, CycleRow, SizeRow
from avrpid.sim import vectors
from avrpid.targets import avrbuild
from avrpid.targets.paths import DEFAULT_CONFIG, REPO, REPORTS

PERFORMANCE = REPO / "docs" / "performance.md"
README = REPO / "README.md"
#: README.md's generated block lies between these two lines.
BEGIN = "<!-- performance:begin -->"
END = "<!-- performance:end -->"

#: How the peer libraries' figures were taken; avrpid's own are taken the same way by reports.py.
PEER_METHOD = "avr-gcc 5.4.0, simavr 1.6"


@dataclass(frozen=True)
class Peer:
    """Another controller's step function, measured like pid_step: figures keyed by Target.flags."""

    name: str  # Markdown
    figures: Mapping[str, Anchor]


#: The controllers avrpid is compared with, measured on the ATmega328P with PEER_METHOD: cycles from the
#: function's first instruction through its ret, bytes of the function alone and with its libgcc helpers.
PEERS = tuple(Peer(name, figures) for name, figures in reports.PEERS.items())

_MCU_NAMES = {"atmega328p": "ATmega328P", "attiny85": "ATtiny85"}


class MissingMeasurements(RuntimeError):
    """A JSON file the documents need is missing or does not hold what they need."""


# --- measuring -------------------------------------------------------------------------------------------


def measure(progress: TextIO | None = sys.stderr) -> None:
    """Write cycles.json, size.json, floor.json, footprint.json, gains.json and pil.json (every default
    scenario) with the tasks' report functions."""
    reports.cycle_report()
    reports.size_report(_demo())
    footprint.floor_report()
    footprint.footprint_report()
    gains.gains_report()
    pil_report.write_json(pil_report.run_all(pil_report.default_scenarios(), progress))


def _demo() -> Path:
    """The demo firmware of the shipped example, whose section sizes size_report prints beside its table."""
    budget = reports.REPORT_CONFIGS[0]
    parsed = config_module.load(DEFAULT_CONFIG)
    return avrbuild.demo_app(reports.config_header(budget), avrbuild.Target(parsed.mcu, "-Os", parsed.f_cpu))


# --- reading ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Measurements:
    cycles: list[CycleRow]
    sizes: list[SizeRow]
    floors: list[FloorRow]
    footprints: list[FootprintRow]
    gains: list[GainsRow]
    pil: list[dict[str, Any]]


def _rows(path: Path, kind: type) -> list:
    names = {field.name for field in fields(kind)}
    return [kind(**{key: value for key, value in entry.items() if key in names}) for entry in _json(path)]


def _json(path: Path) -> list[dict[str, Any]]:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MissingMeasurements(f"{path} is missing: run invoke docs, which measures everything") from None


def load(directory: Path = REPORTS) -> Measurements:
    measurements = Measurements(_rows(directory / "cycles.json", CycleRow), _rows(directory / "size.json", SizeRow),
                                _rows(directory / "floor.json", FloorRow),
                                _rows(directory / "footprint.json", FootprintRow),
                                _rows(directory / "gains.json", GainsRow), _json(directory / "pil.json"))
    scenarios = {entry["scenario"] for entry in measurements.pil}
    expected = {path.stem for path in pil_report.default_scenarios()}
    if scenarios != expected:
        raise MissingMeasurements(f"{directory / 'pil.json'} holds the scenarios {sorted(scenarios)}, not the "
                                  f"default ones {sorted(expected)}: run invoke docs")
    return measurements


# --- cells -----------------------------------------------------------------------------------------------


def _build(flags: str) -> str:
    mcu, optimisation = flags.split(" ", 1)
    return f"{_MCU_NAMES.get(mcu, mcu)} {optimisation}"


def _runs(row: CycleRow | SizeRow, path: str) -> str:
    """What ran: the assembly kernel or the C, and whether the C was forced with -DPID_PORTABLE_C."""
    if "portable C" in row.target:
        return "C, `-DPID_PORTABLE_C`"
    return path


def _span(low: int, high: int) -> str:
    return f"{low}–{high}"


def _bytes(alone: int, with_helpers: int) -> str:
    return reports.bytes_cell(alone, with_helpers, missing="—")


def _bound(row: CycleRow) -> str:
    return reports.bound_cell(row, missing="—", uncovered="not covered", loops="none (loops)")


def _budget(row: CycleRow) -> str:
    budget = reports.cycle_budget(row.configuration, row.target)
    if budget is None:
        return "—"
    met = "met" if row.maximum <= budget.maximum and (
        not budget.gated or row.kernel_bound is None or row.kernel_bound <= budget.maximum) else "**not met**"
    return f"≤ {budget.maximum}, {'gated' if budget.gated else 'reported'}: {met}"


def _size_budget(row: SizeRow) -> str:
    if (row.configuration, row.target) != (reports.REPORT_CONFIGS[0].name, avrbuild.REPORT_TARGETS[0].label):
        return "—"
    met = "met" if row.with_helpers <= reports.SIZE_BUDGET else "**not met**"
    return f"≤ {reports.SIZE_BUDGET}, gated: {met}"


def _versus(row: CycleRow) -> str:
    """AVR221's worst case over ours at the same flags: how many times faster the worst call is."""
    anchor = reports.AVR221.get(row.flags)
    if anchor is None:
        return "—"
    return f"{anchor.cycles_max / row.maximum:.1f}×"


def _configuration(name: str, prefix: str) -> str:
    """The report configuration's name, linked to its TOML file (prefix: the path from the document to REPO)."""
    config = next((config for config in reports.REPORT_CONFIGS if config.name == name), None)
    if config is None:
        return name
    return f"{name} ([`{config.path.name}`]({prefix}{config.path.relative_to(REPO).as_posix()}))"


def _grouped(names: list[str], prefix: str) -> list[str]:
    """Each configuration's cell on its first row only, linked to its file."""
    return [_configuration(name, prefix) if index == 0 or names[index - 1] != name else ""
            for index, name in enumerate(names)]


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = [header, ["---"] * len(header), *rows]
    return "\n".join("| " + " | ".join(cell.replace("|", "\\|") for cell in line) + " |" for line in lines)


# --- the documents ---------------------------------------------------------------------------------------


def _size_of(measurements: Measurements, row: CycleRow) -> SizeRow | None:
    return next((size for size in measurements.sizes
                 if (size.configuration, size.target) == (row.configuration, row.target)), None)


def _calls(measurements: Measurements) -> str:
    counts = sorted({row.calls for row in measurements.cycles})
    return " or ".join(f"{count:,}" for count in counts)


def cycle_table(measurements: Measurements) -> str:
    rows = []
    names = _grouped([row.configuration for row in measurements.cycles], "../")
    for name, row in zip(names, measurements.cycles):
        size = _size_of(measurements, row)
        anchor = reports.AVR221.get(row.flags)
        rows.append([
            name, _build(row.flags), _runs(row, row.path),
            str(row.minimum), str(row.maximum), f"{row.mean:.1f}", _bound(row), _budget(row),
            _bytes(size.pid_step, size.with_helpers) if size else "—",
            "yes" if row.bit_exact else "**no**",
            _span(anchor.cycles_min, anchor.cycles_max) if anchor else "—", _versus(row),
        ])
    return _table(["configuration", "build", "runs", "min", "max", "mean", "bound", "budget",
                   "bytes (+ helpers)", "bit-exact", "AVR221 cycles", "AVR221 worst ÷ ours"], rows)


def _budget_rows(measurements: Measurements, mcu: str) -> list[CycleRow]:
    budget = reports.REPORT_CONFIGS[0].name
    return [row for row in measurements.cycles
            if row.configuration == budget and row.flags.split(" ", 1)[0] == mcu]


def peer_table(measurements: Measurements) -> str:
    rows = []
    for row in _budget_rows(measurements, "atmega328p"):
        size = _size_of(measurements, row)
        name = "avrpid `pid_step`, " + ("portable C" if "portable C" in row.target else row.path)
        rows.append([name, _build(row.flags), _span(row.minimum, row.maximum),
                     _bytes(size.pid_step, size.with_helpers) if size else "—"])
    for peer in PEERS:
        for flags, anchor in peer.figures.items():
            rows.append([peer.name, _build(flags), _span(anchor.cycles_min, anchor.cycles_max),
                         _bytes(anchor.bytes_alone, anchor.bytes_with_helpers)])
    return _table(["controller", "build", "cycles", "bytes (+ helpers)"], rows)


def size_table(measurements: Measurements) -> str:
    paths = {(row.configuration, row.target): row.path for row in measurements.cycles}
    names = _grouped([row.configuration for row in measurements.sizes], "../")
    rows = [[name, _build(row.flags),
             _runs(row, paths.get((row.configuration, row.target), "—")), str(row.pid_step), str(row.with_helpers),
             ", ".join(f"`{name}` {size}" for name, size in row.helpers.items()) or "none",
             _size_budget(row), str(row.special_step), f"{row.state_ram} + {row.params_ram}"]
            for name, row in zip(names, measurements.sizes)]
    return _table(["configuration", "build", "runs", "`pid_step` bytes", "with callees", "callees (bytes)", "budget",
                   "`pid_step_special`", "RAM: `pid_state_t` + `pid_params_t`"], rows)


def floor_table(measurements: Measurements) -> str:
    rows = [[row.firmware, row.calls.replace("pid_", "`pid_").replace(", ", "`, ") + "`", str(row.flash),
             f"≤ {row.budget}, {'gated' if row.gated else 'reported'}: {'met' if row.met else '**not met**'}"]
            for row in measurements.floors]
    return _table(["firmware", "calls", "flash bytes added", "budget"], rows)


def gains_table(measurements: Measurements) -> str:
    rows = [[_build(row.target), str(row.points), str(row.accepted), _span(row.minimum, row.maximum),
             f"{row.mean:.0f}", str(row.refused_maximum), "yes" if row.bit_exact else "**no**"]
            for row in measurements.gains]
    return _table(["build", "points", "accepted", "cycles", "mean", "longest refusal, cycles", "bit-exact"], rows)


def _gains_flash(measurements: Measurements) -> str:
    row = next(row for row in measurements.floors if "params_from_gains" in row.calls)
    return f"{row.flash} bytes (budget {row.budget}: {'met' if row.met else 'not met'})"


def footprint_table(measurements: Measurements) -> str:
    rows = [[row.firmware, str(row.controllers), str(row.layouts), str(row.code), str(row.separately),
             f"{row.library_data} + {row.states}"] for row in measurements.footprints]
    return _table(["firmware", "controllers", "layouts", "avrpid code, bytes", "one build per controller, summed",
                   "RAM: avrpid's data + states"], rows)


def _check(entry: dict[str, Any], name: str) -> dict[str, Any] | None:
    return next((check for check in entry["checks"] if check["name"] == name), None)


def _limited(check: dict[str, Any] | None) -> str:
    if check is None:
        return "—"
    value, bound = check["value"], check["bound"]
    limit = "" if bound is None or math.isinf(bound) else f" (≤ {bound:g})"
    return f"{value:.2f}{limit}"


def pil_table(measurements: Measurements) -> str:
    rows = []
    for entry in measurements.pil:
        checks = entry["checks"]
        passed = sum(1 for check in checks if check["passed"])
        cycles = entry["pid_step_cycles"]
        rows.append([
            f"[{entry['scenario']}](../firmware/scenarios/{entry['scenario']}.toml)", str(entry["samples"]),
            entry["cross_check"], str(entry["missed_samples"]),
            f"{100 * entry['cpu_load']:.2f} % ({entry['busiest_period_cycles']} of {entry['period_cycles']})",
            _span(cycles["min"], cycles["max"]),
            _limited(_check(entry, "max |y PIL − y ideal float|")),
            _limited(_check(entry, "max |y PIL − y host fixed-point|")),
            f"{passed} of {len(checks)}" + ("" if passed == len(checks) else " **failed**"),
        ])
    return _table(["scenario", "samples", "firmware = host `pid_step`", "missed samples",
                   "CPU load, busiest period (cycles)", "`pid_step` cycles", "max |y − ideal float|",
                   "max |y − host fixed point|", "checks passed"], rows)


_PERFORMANCE = """\
<!-- Generated by `invoke docs` (avrpid.report.docs) from build/reports/*.json. Do not edit. -->
# Performance

Every figure on this page is measured, and the page is written from the measurements by `invoke docs`
(also at the end of `invoke report`); `host_tests/test_docs.py` measures again and fails if the page or
the table in the [README](../README.md) differs. Cycle counts are exact: simavr counts every
instruction, so the same code gives the same numbers on any machine. Wall-clock speeds (`invoke bench`)
vary with the machine and are not here.

Method: {method}, 16 MHz. A call's cycles run from `pid_step`'s first instruction through its
`ret`; bytes are those of `pid_step` alone and, in brackets, with the functions it calls (libgcc's
helpers, and in C a static function gcc did not inline). The other libraries below were measured with
the same toolchain and method.

## Cycles per call

The workload is {calls} calls per build (`vectors.cycle_workload`): {gain_sets} gain sets with runtime
`pid_params_t`, each over every pair of extreme inputs, long saturation both ways, cancelling P and D
terms, an integral plus increment beyond int32 both ways, and a random stretch. Every output in those
runs is compared with the model ("bit-exact"). "bound" is the assembly kernel's longest path: the
workload runs every instruction of the kernel and takes every branch both ways, so the successors
simavr logs are the kernel's whole control-flow graph, and its longest path bounds every call, for any
input. It may combine branch outcomes no input produces together, so it can exceed the measured
maximum. The ATtiny85 kernel multiplies in loops and has no such bound. Budgets marked "gated" fail
`invoke cycles --check` and the tests (by the worst case and, where there is one, by the bound);
"reported" ones are shown, not enforced.

{cycle_table}

## Beside other controllers

The budget configuration on the ATmega328P, beside three other controllers' step functions.

{peer_table}

## Code size

`pid_step_special` is the C that manual mode and gain changes hand over to; it is not part of the
automatic step and is counted apart (what it shares with `pid_step` is counted once, under `pid_step`).
RAM is per controller: `pid_state_t` holds its own normalised copy of `pid_params_t`.

{size_table}

## Flash floor

What a firmware links for the functions it calls, on the {footprint_target} with `-ffunction-sections`
and `--gc-sections` ([`footprint.py`](../codegen/avrpid/report/footprint.py)): the program's flash
(text and data: avrpid's functions, the libgcc helpers they call, avr-libc's start-up and the
parameters' initial values) less that of the same program without avrpid. `pid_step` reaches the
mode-change step through the state, where `pid_set_manual` and `pid_set_params` store it, so a
firmware that calls neither links none of it. The filtered PID is
[`firmware/config/filtered.toml`](../firmware/config/filtered.toml), a quadcopter's roll-rate loop.

{floor_table}

## Gains on the device

`pid_params_from_gains` ([`pid_gains.c`](../firmware/src/pid_gains.c)) on the Arduino library's general
controller ([`general.toml`](../firmware/arduino/general.toml)), over {gains_points} random points of its
domain (`vectors.random_gains`: periods from 10 µs to 10 s, gains over nine decades, every weight, the
smallest floats, limits and input ranges, and now and then a bad field), each result compared with the
specification: cycles per accepted call, first instruction through `ret`, and the longest refusal. It
forms every ratio exactly in 224-bit integers, a bit at a time, so its cost is setup-time cost: at
16 MHz the longest call takes {gains_ms} ms. Its flash, beyond `pid_init` and `pid_step`:
{gains_flash}.

{gains_table}

## Several controllers

A program that calls every function of each controller, on the {footprint_target}
([`footprint.py`](../codegen/avrpid/report/footprint.py)): the bytes of avrpid's functions and the
libgcc helpers they call, against the same controllers built one per firmware. Controllers of one
layout share all its code. Layouts share `pid_init`, `pid_set_params`, manual mode and gain changes
(for the kernel's features), so a second layout adds its own `pid_step`, three entry points of a few
bytes, and its shifts and options as data; the shared code is larger than one layout's alone by what
taking those at run time costs, and by an integral width that only one of the layouts has. Every
`pid_state_t` of a firmware holds the fields of every layout's features, so beside the 48-bit
integral's layout the inner loop's state is as large as that one's.

{footprint_table}

The quadcopter's six loops ([`quadcopter.toml`](../firmware/config/quadcopter.toml)): roll and pitch
rate, filtered PIDs with different gains, share one layout with their scalings as data; their code is
{quadcopter}.

## Processor-in-the-loop

The demo firmware in simavr against each scenario's plant ([pil.md](pil.md)). "firmware = host" compares
every output the firmware wrote with `pid_step` on the host fed the same inputs; the deviations are of
the plant output from the ideal floating-point loop and from the host fixed-point loop, in counts, with
the scenario's bound. The CPU load is the busiest sample period's awake cycles over the period.

{pil_table}

## Reading the tables

- **Which code runs.** The assembly kernel serves the layouts without fractional setpoint weights, a
  derivative filter or back-calculation, with a 32-bit integral or a 64-bit one shifted down by 8 or 16
  bits (which it adds and clamps in 48 bits), on every AVR core with MOVW; every other layout, the reduced
  AVRtiny cores, the host and any build with `-DPID_PORTABLE_C` run the C in `pid.c`. Both are
  bit-exact against the model in every row. The kernel is the same code at -Os and -O2.
- **Cores without MUL.** On the ATtiny85 the kernel multiplies by shift and add, which costs a cycle
  more per set bit of the factor, so its worst case is at a factor of 32767; the workload includes it.
  The portable C there calls libgcc's software 32-bit multiply instead.
- **Every feature on.** With fractional weights, the filter or back-calculation there is no assembly
  kernel yet, which is why those budgets are reported rather than met. The C forms P and D in int32
  wherever D fits: with c = 0, or with a filter, which limits D first (with c, the sum of two products
  below 2^31 each is halved exactly before its shift). Only a c of 1 or a fraction without a filter
  forms P + D in int64. The multiplies, the filter's steps and a 64-bit integral's arithmetic are most
  of the cycles.
- **AVR221 at -O2** is cheap partly because its P and D products are 16-bit and wrap
  ([AVR221's defects](avr221.md#2-the-d-product-wraps-on-avr)); the portable C is not required to beat it.
"""


def _headline(measurements: Measurements) -> str:
    flags = ("atmega328p -Os", "atmega328p -O2")
    rows = []
    by_path: dict[str, dict[str, CycleRow]] = {}
    for row in _budget_rows(measurements, "atmega328p"):
        name = "portable C" if "portable C" in row.target else row.path
        by_path.setdefault(name, {})[row.flags] = row
    for name, builds in by_path.items():
        cells = []
        for flag in flags:
            row = builds.get(flag)
            size = _size_of(measurements, row) if row else None
            cells += [_span(row.minimum, row.maximum) if row else "—",
                      _bytes(size.pid_step, size.with_helpers) if size else "—"]
        rows.append([f"**avrpid** `pid_step`, {name}", *cells])
    for peer in PEERS:
        cells = []
        for flag in flags:
            anchor = peer.figures.get(flag)
            cells += [_span(anchor.cycles_min, anchor.cycles_max) if anchor else "—",
                      _bytes(anchor.bytes_alone, anchor.bytes_with_helpers) if anchor else "—"]
        rows.append([peer.name, *cells])
    table = _table(["ATmega328P", "-Os cycles", "-Os bytes (+ helpers)", "-O2 cycles", "-O2 bytes (+ helpers)"],
                   rows)
    return (f"{table}\n\n" + textwrap.fill(
            f"Cycles: fewest–most per call, counted in simavr from the function's first instruction through "
            f"its `ret` (avrpid: over the {_calls(measurements)} calls of its cycle workload); bytes: the "
            f"function alone (with the libgcc helpers it calls); {PEER_METHOD}, the same method for every "
            f"library. "
            f"Every build, the ATtiny85 and the processor-in-the-loop runs: "
            f"[docs/performance.md](docs/performance.md).", width=104, break_on_hyphens=False))


@dataclass(frozen=True)
class Documents:
    performance: str  # docs/performance.md, whole
    headline: str  # README.md's block, between BEGIN and END


def render(measurements: Measurements | None = None) -> Documents:
    measurements = measurements or load()
    performance = _PERFORMANCE.format(
        method=PEER_METHOD, calls=_calls(measurements), gain_sets=len(vectors.GAIN_SETS),
        cycle_table=cycle_table(measurements), peer_table=peer_table(measurements),
        size_table=size_table(measurements), floor_table=floor_table(measurements),
        footprint_target=_build(footprint.TARGET.flags),
        footprint_table=footprint_table(measurements), pil_table=pil_table(measurements),
        gains_table=gains_table(measurements), gains_points=gains.POINTS, gains_flash=_gains_flash(measurements),
        gains_ms=f"{max(row.maximum for row in measurements.gains) / 16_000:.0f}",
        quadcopter=footprint.quadcopter_cell(measurements.footprints, "×"))
    return Documents(performance, _headline(measurements))


_BLOCK = re.compile(rf"(?<={re.escape(BEGIN)}\n).*?(?=^{re.escape(END)}$)", re.DOTALL | re.MULTILINE)


def headline_block(readme: str) -> str:
    """What README.md holds between the markers."""
    match = _BLOCK.search(readme)
    if match is None:
        raise MissingMeasurements(f"README.md has no {BEGIN} ... {END} block on lines of their own")
    return match.group(0)


def splice(readme: str, headline: str) -> str:
    """README.md's text with ``headline`` between the markers."""
    headline_block(readme)
    return _BLOCK.sub(lambda _: headline.rstrip("\n") + "\n", readme, count=1)


def _write(path: Path, text: str) -> bool:
    if path.exists() and path.read_text(encoding="utf-8") == text:
        return False
    path.write_text(text, encoding="utf-8")
    return True


def write(documents: Documents | None = None) -> list[Path]:
    """Write docs/performance.md and README.md's block; returns the files that changed."""
    documents = documents or render()
    changed = []
    if _write(PERFORMANCE, documents.performance):
        changed.append(PERFORMANCE)
    if _write(README, splice(README.read_text(encoding="utf-8"), documents.headline)):
        changed.append(README)
    return changed
