"""pid.c built with avr-gcc and run in simavr: 16-bit int, the real libgcc helpers, bit-exact to the model."""

from __future__ import annotations

import json
import random
import subprocess
from pathlib import Path

import pytest

from avrpid import avrbuild, model, reports, simavr, vectors
from avrpid.avrbuild import Target
from avrpid.paths import REPORTS
from conftest import PROFILE, random_steps

pytestmark = pytest.mark.simavr

RANDOM_PARAMETER_SETS = {"full": 400, "quick": 40}[PROFILE]
STEPS_PER_SET = 256


@pytest.mark.parametrize("gain_set", vectors.GAIN_SETS, ids=lambda gain_set: gain_set.name)
def test_corners_equal_the_model(vector_runner: simavr.VectorRunner, gain_set: vectors.GainSet) -> None:
    samples = vectors.corner_samples()
    assert vector_runner.run(gain_set.params, samples) == model.run(gain_set.params, samples)


def test_random_parameters_and_inputs_equal_the_model(vector_runner: simavr.VectorRunner) -> None:
    generator = random.Random(f"simavr-{vector_runner.target.slug}")
    mismatches = []
    for index in range(RANDOM_PARAMETER_SETS):
        parameters = vectors.random_params(generator)
        samples = vectors.random_samples(seed=generator.getrandbits(32), count=STEPS_PER_SET)
        expected = model.run(parameters, samples)
        actual = vector_runner.run(parameters, samples)
        if actual != expected:
            first = next(i for i, (a, e) in enumerate(zip(actual, expected)) if a != e)
            mismatches.append(f"set {index} {parameters}: step {first} {samples[first]} "
                              f"gave {actual[first]}, model {expected[first]}")
        random_steps[f"simavr-{vector_runner.target.slug}"] += len(samples)
    assert not mismatches, "\n".join(mismatches[:5])


def test_reset_integrator_matches_the_model(vector_runner: simavr.VectorRunner) -> None:
    parameters = vectors.GAIN_SETS[1].params
    reference = model.Pid(parameters)
    samples = vectors.random_samples(seed=3, count=100)
    vector_runner.init(parameters)
    assert vector_runner.steps(samples) == [reference.step(*sample) for sample in samples]
    vector_runner.reset_integrator()
    reference.reset_integrator()
    assert vector_runner.steps(samples) == [reference.step(*sample) for sample in samples]


@pytest.mark.parametrize("optimisation", ["-Os", "-O2"])
def test_demo_app_builds_without_warnings(example_header: Path, optimisation: str) -> None:
    elf = avrbuild.demo_app(example_header, Target("atmega328p", optimisation))
    symbols = avrbuild.symbols(elf)
    assert {"pid_step", "pid_init", "__vector_14"} <= symbols.keys()  # 14: TIMER0_COMPA
    assert avrbuild.section_sizes(elf).flash < 32 * 1024


def test_demo_app_refuses_an_output_range_beyond_its_pwm(example_header: Path, tmp_path: Path) -> None:
    wide = example_header.read_text().replace(
        "#define PID_OUTPUT_MAX                 1023", "#define PID_OUTPUT_MAX                 4095")
    assert wide != example_header.read_text()
    (tmp_path / "pid_config.h").write_text(wide)
    with pytest.raises(avrbuild.BuildError, match=r"set \[output\] min >= 0 and max <= 1023"):
        avrbuild.demo_app(tmp_path / "pid_config.h", Target("atmega328p", "-Os"))


@pytest.fixture(scope="module")
def cycle_rows() -> dict[str, reports.CycleRow]:
    rows, text = reports.cycle_report()
    assert "pid_step cycles per call" in text
    return {row.target: row for row in rows}


def test_cycle_report_is_bit_exact_and_written_as_json(cycle_rows: dict[str, reports.CycleRow]) -> None:
    for row in cycle_rows.values():
        assert row.bit_exact, row
        assert row.calls == sum(len(samples) for _, samples in vectors.cycle_workload())
        assert 0 < row.minimum <= row.mean <= row.maximum, row
    written = json.loads((REPORTS / "cycles.json").read_text())
    assert [entry["target"] for entry in written] == [target.label for target in avrbuild.REPORT_TARGETS]


def test_cycle_gate_passes(cycle_rows: dict[str, reports.CycleRow]) -> None:
    # simavr counts are deterministic, so a budget can be asserted, unlike a wall-clock time.
    assert reports.budget_failures(list(cycle_rows.values())) == []
    gated = [label for label in cycle_rows if reports.is_gated(label)]
    assert len(gated) == len(avrbuild.REPORT_TARGETS) - 1  # only the portable C at -O2 is exempt
    assert cycle_rows["atmega328p -O2 asm kernel"].maximum <= reports.AVR221["atmega328p -O2"].cycles_max


def test_assembly_kernel_is_used_only_where_there_is_mul() -> None:
    def step_bytes(target: Target) -> bytes:
        elf = avrbuild.vector_runner(target)
        listing = subprocess.run(["avr-objdump", "-d", str(elf)], capture_output=True, text=True, check=True).stdout
        body = listing.split("<pid_step>:", 1)[1].split("\n\n", 1)[0]
        return body.encode()

    kernel = step_bytes(Target("atmega328p", "-Os"))
    assert b"mul\t" in kernel and b"call" not in kernel  # inline MULs, no libgcc helper
    assert step_bytes(Target("atmega328p", "-Os")) == step_bytes(Target("atmega328p", "-O2"))
    assert b"call" in step_bytes(Target("atmega328p", "-Os", portable_c=True))
    assert b"mul\t" not in step_bytes(Target("attiny85", "-Os"))


def test_size_report_counts_pid_step_and_its_libgcc_helpers(example_header: Path) -> None:
    elf = avrbuild.demo_app(example_header, Target("atmega328p", "-Os"))
    rows, text = reports.size_report(elf)
    listing = subprocess.run(["avr-nm", "-S", str(avrbuild.vector_runner(avrbuild.REPORT_TARGETS[0]))],
                             capture_output=True, text=True, check=True).stdout
    nm_size = next(int(line.split()[1], 16) for line in listing.splitlines() if line.endswith(" pid_step"))
    assert rows[0].pid_step == nm_size  # the disassembly-based size agrees with the symbol table
    assert rows[0].with_helpers == rows[0].pid_step + sum(rows[0].helpers.values())
    assert all(name.startswith("__") for row in rows for name in row.helpers)
    # 14 bytes of pid_params_t, integral and three derived int32 limits, the last measurement and its flag.
    assert {row.state_ram for row in rows} == {14 + 4 * 4 + 2 + 1}
    assert "demo firmware" in text and (REPORTS / "size.json").exists()
