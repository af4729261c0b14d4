"""Processor-in-the-loop: the demo firmware in simavr against the plants, and what the report shows."""

from __future__ import annotations

import dataclasses
import io
import shutil
import subprocess
import textwrap
import tomllib
from pathlib import Path

import pytest

from avrpid.gen.config import ConfigError
from avrpid.report import page as report_page
from avrpid.report import pil_report, reports
from avrpid.sim import pil, scenario
from avrpid.targets.paths import DEFAULT_CONFIG, REPORTS

pytestmark = pytest.mark.simavr

OVERRUN = Path(__file__).parent / "scenarios" / "overrun.toml"


@pytest.fixture(scope="module", params=pil_report.default_scenarios(), ids=lambda path: path.stem)
def result(request: pytest.FixtureRequest) -> pil_report.ScenarioResult:
    return pil_report.run_scenario(request.param, progress=None)


def test_scenario_meets_every_bound(result: pil_report.ScenarioResult) -> None:
    failed = [check for check in result.checks if not check.passed]
    assert not failed, failed
    # A measurement without a bound would pass whatever it is: every shipped scenario states them all.
    unchecked = [check.name for check in result.checks if not check.checked]
    assert not unchecked, unchecked
    stated = tomllib.loads(result.scenario.text)["bounds"]
    assert {"max_iae", "max_overshoot", "max_settling_time"} <= set(stated)
    assert result.cross.first_divergence is None
    assert len(result.run.outputs) == result.scenario.samples - 1  # every timer tick after the first T


def test_a_bound_left_out_is_reported_as_not_checked() -> None:
    check = pil.bounded("step at 0 s: IAE", 12.5, None)
    assert check.passed and not check.checked
    assert not pil.bounded("step at 0 s: IAE", 12.5, 12.0).passed
    assert pil_report.check_line(check) == "     ok   step at 0 s: IAE: 12.5 (not checked: no bound stated)"
    assert pil_report.check_line(pil.bounded("IAE", 12.5, 20.0)) == "     ok   IAE: 12.5 (bound 20)"


def test_firmware_reads_exactly_what_the_plant_and_schedule_present(result: pil_report.ScenarioResult) -> None:
    run = result.run
    assert run.measurements == [pil.adc_reading(y) for y in run.plant_outputs]
    assert run.setpoints == [result.scenario.setpoint_at(moment) for moment in run.times]
    limits = result.scenario.derived.config
    assert all(limits.output_min <= u <= limits.output_max for u in run.outputs)


def test_samples_are_paced_by_the_timer(result: pil_report.ScenarioResult) -> None:
    # Timer0 makes a flag every T; the main loop samples right after, so the spacing is T to a few µs.
    # The first gap is 12 ADC clocks (96 µs) short: the first conversion after enabling takes 25, not 13.
    spacing = [b - a for a, b in zip(result.run.times, result.run.times[1:])]
    assert abs(spacing[0] - result.scenario.sample_period + 12 * 128 / 16e6) < 20e-6
    assert max(abs(gap - result.scenario.sample_period) for gap in spacing[1:]) < 20e-6


def test_cpu_load_accounts_for_adc_and_pid_step(result: pil_report.ScenarioResult) -> None:
    run = result.run
    # Two conversions of 13 ADC clocks at f_cpu/128, plus at least one pid_step, per period.
    floor = 2 * 13 * 128 + run.step_cycles.minimum
    assert all(floor <= busy < run.period_cycles for busy in run.busy_cycles[1:])
    assert run.step_cycles.calls == len(run.outputs)


def test_adc_millivolts_round_trip_through_simavrs_conversion() -> None:
    # simavr converts an input of m millivolts to m·1023 // AVCC.
    assert all(pil.millivolts_for(count) * 1023 // pil.AVCC_MILLIVOLTS == count for count in range(1024))


def test_too_short_a_period_is_detected_as_overrun() -> None:
    result = pil_report.run_scenario(OVERRUN, progress=None)
    assert result.run.overruns > 0
    assert not result.passed
    failed = {check.name for check in result.checks if not check.passed}
    assert "missed samples (firmware overrun count)" in failed
    assert "CPU load of the busiest period" in failed


def test_invoke_pil_fails_on_an_overrunning_scenario() -> None:
    completed = subprocess.run(["invoke", "pil", "--scenario", str(OVERRUN)], capture_output=True, text=True,
                               check=False)
    assert completed.returncode == 1
    assert "FAIL overrun" in completed.stdout and "PIL bounds failed" in completed.stderr


def test_cross_check_names_the_first_diverging_sample() -> None:
    run = pil.run(scenario.load(pil_report.default_scenarios()[0]), progress=None)
    tampered = dataclasses.replace(run, outputs=[*run.outputs[:5], run.outputs[5] + 1, *run.outputs[6:]])
    checked = pil.cross_check(tampered)
    assert checked.first_divergence == 5
    assert checked.describe(tampered).startswith(f"sample 5 at {run.times[5]:.4f} s")


def test_progress_goes_to_stderr_with_percentage_and_simulated_time() -> None:
    stream = io.StringIO()
    pil.run(scenario.load(pil_report.default_scenarios()[0]), progress=stream)
    lines = stream.getvalue().splitlines()
    assert len(lines) >= 9
    assert "50 %" in lines[4] and "s simulated" in lines[4]


SCENARIO_ERRORS = [
    ('type = "fopdt"', 'type = "fodpt"', "plant.type"),
    ("time_constant = 0.5", "time_constant = 0.5\ndead_time = 0.015", "plant.dead_time"),
    ("setpoints = [[0.0, 300]]", "setpoints = [[0.0, 3000]]", "scenario.setpoints[0]"),
    ("setpoints = [[0.0, 300]]", "setpoints = [[1.0, 300], [0.5, 200]]", "scenario.setpoints[1]"),
    ("duration = 2.0", "duration = 0", "scenario.duration"),
    ("[bounds]", "[bounds]\nmax_wobble = 1", "bounds.max_wobble"),
]
BASE = textwrap.dedent("""\
    [pid]
    sample_period = 0.01
    kp = 2.0
    ti = 0.1
    [plant]
    type = "fopdt"
    gain = 1.0
    time_constant = 0.5
    [scenario]
    duration = 2.0
    setpoints = [[0.0, 300]]
    [bounds]
""")


@pytest.mark.parametrize(("original", "replacement", "field"), SCENARIO_ERRORS, ids=[e[2] for e in SCENARIO_ERRORS])
def test_bad_scenarios_name_the_field(tmp_path: Path, original: str, replacement: str, field: str) -> None:
    assert original in BASE
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace(original, replacement))
    with pytest.raises(ConfigError) as raised:
        scenario.load(path)
    assert raised.value.field == field


def test_report_page_renders_completely_in_headless_chromium(tmp_path: Path) -> None:
    browser = shutil.which("chromium")
    assert browser, "the report test needs Debian's chromium: run `invoke setup` as root"
    # The default scenarios and a tune, whose figure has no reference loops, only the host's replay.
    tune = pil_report.SCENARIOS / "autotune" / "fopdt_lag_0_3.toml"
    results = pil_report.run_all([*pil_report.default_scenarios(), tune], progress=None)
    cycle_rows, _ = reports.cycle_report()
    from avrpid.gen import cli
    from avrpid.targets import avrbuild
    header = tmp_path / "pid_config.h"
    cli.generate(DEFAULT_CONFIG, header)
    demo = avrbuild.demo_app(header, avrbuild.Target("atmega328p", "-Os"))
    size_rows, _ = reports.size_report(demo)
    page = report_page.build(results, cycle_rows, size_rows, demo)
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run([browser, *flags, "--virtual-time-budget=5000", "--dump-dom", page.as_uri()],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    expected_images = len(results) + 1  # a figure per scenario, and the anti-windup comparison
    assert f'data-images="{expected_images}"' in dom and 'data-broken-images="0"' in dom
    for result in results:
        assert f'id="{result.scenario.name}"' in dom
    assert "Cycles per pid_step call" in dom and "asm kernel" in dom and "PID_P_FACTOR" in dom
    assert "Anti-windup after a long saturation" in dom and "every feature" in dom
    # Every peer library beside avrpid, in the cycle and the byte table, with its measured figures.
    for name, anchors in reports.PEERS.items():
        title = name.replace("`", "")
        assert dom.count(f"{title} min–max") == 1 and dom.count(f"{title} (with helpers)") == 1
        assert all(f"{anchor.cycles_min}–{anchor.cycles_max}" in dom for anchor in anchors.values())
    screenshot = REPORTS / "index.png"
    subprocess.run([browser, *flags, "--hide-scrollbars", "--window-size=1200,2400",
                    f"--screenshot={screenshot}", page.as_uri()], capture_output=True, check=True, timeout=120)
    assert screenshot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


CASCADE = pil_report.SCENARIOS / "cascade" / "motor.toml"


@pytest.fixture(scope="module")
def cascade() -> pil_report.ScenarioResult:
    return pil_report.run_scenario(CASCADE, progress=None)


def test_a_cascade_runs_both_controllers_in_one_firmware_and_both_equal_the_host(
        cascade: pil_report.ScenarioResult) -> None:
    failed = [check for check in cascade.checks if not check.passed]
    assert not failed, failed
    run, outer = cascade.run, cascade.scenario.outer
    assert outer is not None and cascade.scenario.derived.config.name == "inner"
    # 3 s at 1 ms and at 10 ms: every timer tick after the first T, and every tenth of them.
    assert len(run.outputs) == cascade.scenario.samples - 1
    assert len(run.outer_outputs) == (cascade.scenario.samples - 1 + 9) // 10
    assert pil.cross_check(run).first_divergence is None
    assert pil.cross_check_outer(run).first_divergence is None
    # The inner loop's setpoint is what the outer loop last output, and the firmware reads what is presented.
    assert set(run.setpoints) <= set(run.outer_outputs)
    assert run.outer_setpoints == [cascade.scenario.setpoint_at(moment) for moment in run.outer_times]
    assert run.outer_measurements == [pil.adc_reading(y) for y in run.outer_plant_outputs]
    assert run.measurements == [pil.adc_reading(y) for y in run.plant_outputs]


def test_the_cascade_firmware_holds_one_step_function_per_layout(cascade: pil_report.ScenarioResult) -> None:
    from avrpid.targets import avrbuild

    _, elf = pil.build_firmware(cascade.scenario)
    names = set(avrbuild.symbols(elf))
    # A P outer loop and a PI inner loop: two layouts, each with its own step; nothing of a third.
    assert {"pid_step_l0", "pid_step_l1", "pid_init_l0", "pid_init_l1"} <= names
    assert not any(name.endswith("_l2") for name in names)
