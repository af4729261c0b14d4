"""pid.c built with avr-gcc and run in simavr: 16-bit int, the real libgcc helpers, bit-exact to the model."""

from __future__ import annotations

import json
import random
import re
import subprocess
from pathlib import Path

import pytest

from avrpid import model
from avrpid.gen import config, factors
from avrpid.report import reports
from avrpid.sim import vectors
from avrpid.targets import avrbuild, simavr
from avrpid.targets.avrbuild import Target
from avrpid.targets.paths import REPORTS
from modes import run_script
from support import LAYOUT_CONFIGS, PROFILE, calls, mnemonics, random_steps

pytestmark = pytest.mark.simavr

RANDOM_PARAMETER_SETS = {"full": 400, "quick": 40}[PROFILE]
STEPS_PER_SET = 256


@pytest.mark.parametrize("gain_set", vectors.GAIN_SETS, ids=lambda gain_set: gain_set.name)
def test_corners_equal_the_model(vector_runner: simavr.VectorRunner, gain_set: vectors.GainSet) -> None:
    samples = vectors.corner_samples()
    assert vector_runner.run(gain_set.params, samples) == model.run(vector_runner.layout, gain_set.params, samples)


def test_random_parameters_and_inputs_equal_the_model(vector_runner: simavr.VectorRunner) -> None:
    generator = random.Random(f"simavr-{vector_runner.target.slug}")
    mismatches = []
    for index in range(RANDOM_PARAMETER_SETS):
        parameters = vectors.random_params(generator)
        samples = vectors.random_samples(seed=generator.getrandbits(32), count=STEPS_PER_SET)
        expected = model.run(vector_runner.layout, parameters, samples)
        actual = vector_runner.run(parameters, samples)
        if actual != expected:
            first = next(i for i, (a, e) in enumerate(zip(actual, expected)) if a != e)
            mismatches.append(f"set {index} {parameters}: step {first} {samples[first]} "
                              f"gave {actual[first]}, model {expected[first]}")
        random_steps[f"simavr-{vector_runner.target.slug}"] += len(samples)
    assert not mismatches, "\n".join(mismatches[:5])


MODE_SCRIPTS = {"full": 12, "quick": 3}[PROFILE]
LAYOUT_PARAMETER_SETS = {"full": 40, "quick": 6}[PROFILE]


def test_mode_and_gain_changes_match_the_model(vector_runner: simavr.VectorRunner) -> None:
    """Manual mode, bumpless parameter changes and integral resets, interleaved with steps."""
    generator = random.Random(f"modes-{vector_runner.target.slug}")
    failures = []
    for _ in range(MODE_SCRIPTS):
        parameters = vectors.random_params(generator)
        vector_runner.init(parameters)
        failures.append(run_script(vector_runner, vector_runner.layout, parameters,
                                   vectors.random_samples(generator.getrandbits(32), 300), generator))
    assert [failure for failure in failures if failure] == []


def test_every_layout_equals_the_model_on_target(layout_runner: simavr.VectorRunner) -> None:
    """Weights, filter, back-calculation, reverse and each scaling, with 16-bit int and real libgcc."""
    generator = random.Random(f"layout-{layout_runner.target.slug}-{layout_runner.layout}")
    failures = []
    for gain_set in vectors.GAIN_SETS:
        layout_runner.init(gain_set.params)
        failures.append(run_script(layout_runner, layout_runner.layout, gain_set.params,
                                   vectors.corner_samples(), generator))
    for _ in range(LAYOUT_PARAMETER_SETS):
        parameters = vectors.random_params(generator)
        samples = vectors.random_samples(generator.getrandbits(32), STEPS_PER_SET)
        layout_runner.init(parameters)
        failures.append(run_script(layout_runner, layout_runner.layout, parameters, samples, generator))
        random_steps[f"simavr-{layout_runner.target.slug}-{layout_runner.config_header.parent.name}"] += len(samples)
    assert [failure for failure in failures if failure] == []


@pytest.mark.parametrize("optimisation", ["-Os", "-O2"])
def test_demo_app_builds_without_warnings(example_header: Path, optimisation: str) -> None:
    elf = avrbuild.demo_app(example_header, Target("atmega328p", optimisation))
    symbols = avrbuild.symbols(elf)
    assert {"pid_step_l0", "pid_init_l0", "__vector_14"} <= symbols.keys()  # 14: TIMER0_COMPA
    assert avrbuild.section_sizes(elf).flash < 32 * 1024


def test_demo_app_refuses_an_output_range_beyond_its_pwm(example_header: Path, tmp_path: Path) -> None:
    wide = re.sub(r"^(#define PID_OUTPUT_MAX +)1023", r"\g<1>4095", example_header.read_text(), flags=re.MULTILINE)
    assert wide != example_header.read_text()
    (tmp_path / "pid_config.h").write_text(wide)
    with pytest.raises(avrbuild.BuildError, match=r"set \[output\] min >= 0 and max <= 1023"):
        avrbuild.demo_app(tmp_path / "pid_config.h", Target("atmega328p", "-Os"))


@pytest.mark.parametrize(("period", "f_cpu", "expected"), [
    # 16 MHz, 10 ms: 256·125 cycles = 2 ms per interrupt, five interrupts, exact.
    (0.01, 16_000_000, (256, 124, 5)),
    # 1 MHz, 1 s: 64·125 cycles = 8 ms per interrupt, 125 of them, exact; no exact choice takes fewer.
    (1.0, 1_000_000, (64, 124, 125)),
])
def test_demo_timer_is_chosen_by_the_build(period: float, f_cpu: int, expected: tuple[int, int, int]) -> None:
    timer = avrbuild.demo_timer(period, f_cpu)
    assert (timer.prescaler, timer.compare, timer.interrupts_per_sample) == expected
    assert timer.achieved_period == pytest.approx(period)


def test_demo_build_refuses_a_period_its_timer_cannot_keep(example_header: Path, tmp_path: Path) -> None:
    # 100 µs at 1 MHz is 100 cycles per sample: below the 1000 cycles an interrupt may take.
    with pytest.raises(avrbuild.BuildError, match=r"pid.sample_period: the demo app cannot time 0.0001 s"):
        avrbuild.demo_timer(1e-4, 1_000_000)
    fast = example_header.read_text().replace("10000UL", "100UL")
    (tmp_path / "pid_config.h").write_text(fast)
    with pytest.raises(avrbuild.BuildError, match=r"cannot time 0.0001 s"):
        avrbuild.demo_app(tmp_path / "pid_config.h", Target("atmega328p", "-Os", 1_000_000))


@pytest.fixture(scope="module")
def cycle_rows() -> dict[tuple[str, str], reports.CycleRow]:
    rows, text = reports.cycle_report()
    assert "pid_step cycles per call" in text
    return {(row.configuration, row.target): row for row in rows}


BUDGET = reports.REPORT_CONFIGS[0].name


def test_cycle_report_is_bit_exact_and_written_as_json(cycle_rows: dict[tuple[str, str], reports.CycleRow]) -> None:
    for row in cycle_rows.values():
        assert row.bit_exact, row
        assert row.calls == sum(len(samples) for _, samples in vectors.cycle_workload())
        assert 0 < row.minimum <= row.mean <= row.maximum, row
    written = json.loads((REPORTS / "cycles.json").read_text())
    assert [(entry["configuration"], entry["target"]) for entry in written] == [
        (config.name, target.label) for config in reports.REPORT_CONFIGS for target in config.targets]
    # Compile-time selection: the budget configuration runs the kernel, the one with every feature the C.
    assert cycle_rows[BUDGET, "atmega328p -Os asm kernel"].path == "asm kernel"
    assert cycle_rows["every feature", "atmega328p -Os asm kernel"].path == "C"


def test_cycle_gate_passes(cycle_rows: dict[tuple[str, str], reports.CycleRow]) -> None:
    # simavr counts are deterministic, so a budget can be asserted, unlike a wall-clock time.
    assert reports.budget_failures(list(cycle_rows.values())) == []
    # Every build of the budget configuration but the portable C at -O2 beats AVR221's worst case.
    required = [row for row in cycle_rows.values() if reports.beats_avr221(row) is not None]
    assert len(required) == len(avrbuild.REPORT_TARGETS) - 1
    assert all(row.maximum < reports.AVR221[row.flags].cycles_max for row in required)
    # The cycle budgets are all reported against a row of the report, and every kernel build of the
    # budget configuration is gated, by its worst case and, with MUL, by its longest path as well.
    assert {(budget.configuration, budget.target) for budget in reports.CYCLE_BUDGETS} <= cycle_rows.keys()
    kernel_budgets = [budget for budget in reports.CYCLE_BUDGETS
                      if budget.configuration == BUDGET and cycle_rows[BUDGET, budget.target].path == "asm kernel"]
    assert len(kernel_budgets) == 3 and all(budget.gated for budget in kernel_budgets)
    assert all(cycle_rows[BUDGET, budget.target].kernel_bound <= budget.maximum
               for budget in kernel_budgets if budget.maximum == 200)
    # Compile-time selection: a PI (no D compiled) costs less than the PID, which costs less than
    # every feature on.
    pi, pid = cycle_rows["PI", "atmega328p -Os asm kernel"], cycle_rows[BUDGET, "atmega328p -Os asm kernel"]
    everything = cycle_rows["every feature", "atmega328p -Os asm kernel"]
    assert pi.maximum < pid.maximum < everything.maximum


def test_assembly_kernel_multiplies_inline_with_or_without_mul(example_header: Path) -> None:
    def step_code(target: Target) -> list[str]:
        elf = avrbuild.vector_runner(target, example_header)
        # The C step's work is in its automatic step, which pid_step() jumps to past the hand-over.
        function = "pid_automatic_step_l0" if target.portable_c else "pid_step_l0"
        # Mnemonics and operands without the disassembler's comments; the jump to the C moves with the code.
        return [instruction.text.split(";")[0].strip() for instruction in avrbuild.instructions(elf, function)
                if "pid_step_special" not in instruction.text]

    kernel = step_code(Target("atmega328p", "-Os"))
    assert "mul" in mnemonics(kernel) and not calls(kernel)  # inline MULs, no libgcc helper
    assert kernel == step_code(Target("atmega328p", "-O2"))
    assert calls(step_code(Target("atmega328p", "-Os", portable_c=True)))
    shift_and_add = step_code(Target("attiny85", "-Os"))
    assert "mul" not in mnemonics(shift_and_add) and not calls(shift_and_add) and "ror" in mnemonics(shift_and_add)
    assert calls(step_code(Target("attiny85", "-Os", portable_c=True)))  # libgcc's __mulsi3



@pytest.mark.parametrize(("maximum", "bound", "failing"), [(200, 200, False), (199, 201, True), (201, 201, True),
                                                        (200, None, False)])
def test_a_gated_budget_fails_on_the_worst_case_or_the_longest_path(maximum: int, bound: int | None,
                                                                      failing: bool) -> None:
    row = reports.CycleRow(BUDGET, "atmega328p -Os asm kernel", "atmega328p -Os", "asm kernel", 10, 100, maximum,
                           150.0, True, True, bound)
    failures = reports.budget_failures([row])
    assert bool(failures) == failing
    assert all("budget 200" in failure for failure in failures)

#: The report's kernel configurations and every extra layout the kernel runs.
KERNEL_CONFIGS = [configuration for configuration in (
    *(report for report in reports.REPORT_CONFIGS if report.name in (BUDGET, "PI", "PI, 64-bit integral")),
    *(reports.ReportConfig(name, path, ()) for name, path in LAYOUT_CONFIGS.items()),
) if factors.derive(config.load(configuration.path), allow_coarse=True).layout.runs_assembly_kernel]


@pytest.mark.parametrize("target", [Target("atmega328p", "-Os"), Target("attiny85", "-Os")], ids=lambda t: t.slug)
@pytest.mark.parametrize("config", KERNEL_CONFIGS, ids=lambda config: config.path.stem)
def test_cycle_workload_covers_the_kernel_and_comes_within_2_cycles_of_its_longest_path(
        target: Target, config: reports.ReportConfig) -> None:
    """The worst case the cycle report takes is over the whole kernel: no instruction it never ran,
    no branch it took only one way; and no path through the kernel is much slower than it."""
    row = reports.measure_cycles(config, target)
    assert row.path == "asm kernel" and row.kernel_covered
    if target.mcu in avrbuild.MUL_MCUS:
        assert row.kernel_bound is not None and row.maximum <= row.kernel_bound <= row.maximum + 2
    else:
        assert row.kernel_bound is None  # the shift-and-add loops: no static bound


def test_longest_path_follows_the_logged_edges_and_stops_at_ret(example_header: Path) -> None:
    """Two calls with the same inputs take one path but for the history branch, whose two ways cost
    the same: the longest path over their edges must add up to exactly the cycles simavr timed."""
    runner = simavr.VectorRunner(Target("atmega328p", "-Os"), example_header)
    runner.init(vectors.GAIN_SETS[0].params)
    runner.log_successors(runner.step_function)
    runner.steps([(100, 40), (100, 40)])
    calls = runner.take_cycles()
    paths = reports.kernel_paths(runner)
    assert len(paths.one_way) > 10  # a single path: most branches went one way
    assert paths.bound == calls.maximum


def test_size_report_counts_pid_step_and_its_libgcc_helpers(example_header: Path) -> None:
    elf = avrbuild.demo_app(example_header, Target("atmega328p", "-Os"))
    rows, text = reports.size_report(elf)
    budget_row = rows[0]
    assert (budget_row.configuration, budget_row.target) == (BUDGET, "atmega328p -Os asm kernel")
    runner_elf = avrbuild.vector_runner(avrbuild.REPORT_TARGETS[0], example_header)
    listing = subprocess.run(["avr-nm", "-S", str(runner_elf)], capture_output=True, text=True, check=True).stdout
    nm_size = next(int(line.split()[1], 16) for line in listing.splitlines() if line.endswith(" pid_step_l0"))
    assert budget_row.pid_step == nm_size  # the disassembly-based size agrees with the symbol table
    assert budget_row.with_helpers == budget_row.pid_step + sum(budget_row.helpers.values())
    # The kernel calls nothing; manual mode and gain changes jump to the step pid_set_manual or pid_set_params
    # stored in the state.
    assert budget_row.helpers == {}
    assert reports.size_failures(rows) == []
    # The parameters: three factors, two output limits (5 x 2), two integral limits (2 x 4) and the scaling's
    # four shifts. The state: its copy of them (22), the integral and two thresholds (3 x 4), the last
    # measurement, the manual output and the three old gains of a pending change (5 x 2), the flags (1)
    # and the mode-change step's address (2).
    assert budget_row.params_ram == 5 * 2 + 2 * 4 + 4
    assert budget_row.state_ram == 22 + 3 * 4 + 5 * 2 + 1 + 2
    assert "demo firmware" in text and (REPORTS / "size.json").exists()
