"""The relay autotuner: pid_autotune.c against its specification (avrpid.autotune), on the host and in the
loop, and what the tune is held to: the exact limit cycle, avrpid identify, margins, noise and faults."""

from __future__ import annotations

import dataclasses
import math
import random
import statistics
import struct
from fractions import Fraction
from pathlib import Path

import pytest

from avrpid import autotune, cli
from avrpid.gen.config import ZIEGLER_NICHOLS, ConfigError
from avrpid.report import autotune_report
from avrpid.sim import pil, scenario
from avrpid.sim import simulation as sim
from avrpid.targets import host
from avrpid.targets.paths import DEFAULT_CONFIG, FIRMWARE
from avrpid.tune import autotune_pil
from avrpid.tune.rules import TYREUS_LUYBEN
from support import generated_header

SCENARIOS = FIRMWARE / "scenarios" / "autotune"
NOISE_RUNS = autotune_report.NOISE_RUNS
#: The spread of Kp over the noise runs, as a coefficient of variation.
NOISE_CV_MAX = 0.05


@pytest.fixture(scope="module", params=host.VARIANTS)
def tuner_module(request: pytest.FixtureRequest):
    return host.build_autotune(generated_header("default", DEFAULT_CONFIG), request.param)


def random_config(rng: random.Random) -> autotune.Config:
    """A configuration pid_autotune_start() accepts, over the ranges of its fields."""
    while True:
        band_min = rng.randint(-32767, 30000)
        band_max = rng.randint(band_min, min(32767, band_min + rng.choice((50, 1000, 40000))))
        amplitude = rng.randint(1, 2000)
        low = rng.randint(-32768, 32767 - 2 * amplitude)
        high = rng.randint(low + 2 * amplitude, 32767)
        timeout = rng.randint(2, rng.choice((20, 300, autotune.HALF_CYCLE_MAX)))
        config = autotune.Config(
            sample_period_us=rng.randint(1, 10**9), setpoint=rng.randint(band_min, band_max),
            hysteresis=rng.randint(0, 20), bias=rng.randint(low + amplitude, high - amplitude), amplitude=amplitude,
            output_min=low, output_max=high, safe_output=rng.randint(low, high), band_min=band_min, band_max=band_max,
            response_counts=rng.randint(1, 10), response_timeout=rng.randint(1, timeout), half_cycle_timeout=timeout,
            agree_cycles=rng.randint(2, autotune.AGREE_CYCLES_MAX), max_cycles=rng.randint(8, 255),
            tolerance=rng.randint(1, 255), options=rng.randint(0, 3))
        if config.refusal() is None:
            return config


def measurements(rng: random.Random, config: autotune.Config, count: int) -> list[int]:
    """Readings that drive the relay: a noisy oscillation about the setpoint, now and then out of the band."""
    period, swing = rng.randint(4, 60), rng.randint(1, 4 * (config.hysteresis + 3))
    values = []
    for index in range(count):
        value = config.setpoint + round(swing * math.sin(2 * math.pi * index / period)) + rng.randint(-2, 2)
        if rng.random() < 0.002:
            value = rng.randint(-32768, 32767)
        values.append(max(-32768, min(32767, value)))
    return values


@pytest.mark.parametrize("seed", range(40))
def test_host_c_equals_the_model(tuner_module, seed: int) -> None:
    rng = random.Random(seed)
    config = random_config(rng)
    readings = measurements(rng, config, 3000)
    model = autotune.Tuner.start(config, readings[0])
    device = host.HostTuner(tuner_module, config, readings[0])
    for index, reading in enumerate(readings):
        assert device.step(reading) == model.step(reading), f"sample {index}"
        assert device.status == model.status, f"sample {index}"
    assert device.result() == model.result()
    assert device.report() == model.report()
    for rule in autotune.RULES:
        assert device.gains(rule) == model.gains(rule)


def test_the_random_runs_reach_a_finished_tune_and_both_frequent_aborts() -> None:
    """The comparison above sees tunes that finish, leave the band and stall; the other ends have tests of
    their own below."""
    ends = set()
    for seed in range(40):
        rng = random.Random(seed)
        config = random_config(rng)
        readings = measurements(rng, config, 3000)
        model = autotune.Tuner.start(config, readings[0])
        for reading in readings:
            model.step(reading)
        ends.add(model.status)
    assert {autotune.DONE, autotune.ABORT_BAND, autotune.ABORT_NO_RESPONSE} <= ends


def square_wave(low: int, high: int, halves: list[int]) -> list[int]:
    """Readings at high and low alternately, for the given half-cycle lengths, starting low."""
    readings = []
    for index, length in enumerate(halves):
        readings += [low if index % 2 == 0 else high] * length
    return readings


WIDEST = autotune.Config(10**9, 0, 1, 0, 32767, -32768, 32767, 5, -16383, 16384, 1, 32767, 32767,
                         agree_cycles=8, max_cycles=255, tolerance=255)
ENDS = {
    # A relay at the widest: amplitude 32767, eight cycles of half-cycles near the limit, swings of 32767.
    "done, at every limit": (WIDEST, square_wave(-16383, 16384, [32767] * 20), autotune.DONE),
    "timeout": (dataclasses.replace(WIDEST, half_cycle_timeout=100, response_timeout=100),
                [-50 + index for index in range(200)], autotune.ABORT_TIMEOUT),
    "unsettled": (dataclasses.replace(WIDEST, agree_cycles=3, max_cycles=6, tolerance=1),
                  square_wave(-100, 100, [5, 5, 10, 10, 5, 5, 20, 20, 5, 5, 40, 40, 5, 5, 80, 80, 5, 5]),
                  autotune.ABORT_UNSETTLED),
    "config": (dataclasses.replace(WIDEST, tolerance=0), [0] * 10, autotune.ABORT_CONFIG),
}


@pytest.mark.parametrize("name", ENDS)
def test_every_end_of_a_tune_equals_the_model(tuner_module, name: str) -> None:
    config, readings, expected = ENDS[name]
    model = autotune.Tuner.start(config, readings[0])
    device = host.HostTuner(tuner_module, config, readings[0])
    for index, reading in enumerate(readings):
        assert device.step(reading) == model.step(reading), f"sample {index}"
    assert device.status == model.status == expected
    assert device.report() == model.report() and device.result() == model.result()
    for rule in autotune.RULES:
        assert device.gains(rule) == model.gains(rule)


def test_the_header_s_rules_are_the_model_s(tuner_module) -> None:
    for rule in autotune.RULES:
        assert getattr(tuner_module.lib, f"PID_AUTOTUNE_RULE_{rule.upper().replace('-', '_')}") == \
            autotune.rule_code(rule)


def test_a_tune_of_a_plant_equals_the_model(tuner_module) -> None:
    """A whole relay experiment on a sampled FOPDT, host C against the model, to the gains."""
    config = autotune.Config(100_000, 500, 2, 400, 200, 0, 1023, 0, 0, 900, 4, 200, 2000, agree_cycles=4)
    plant = sim.first_order(1.0, 5.0, 0.1, dead_time=1.0)
    plant.reset()
    first = sim.measurement_of(plant.output, (0, 1023))
    model, device = autotune.Tuner.start(config, first), host.HostTuner(tuner_module, config, first)
    while model.status == autotune.RUNNING:
        reading = sim.measurement_of(plant.output, (0, 1023))
        output = model.step(reading)
        assert device.step(reading) == output
        plant.step(output)
    assert model.status == device.status == autotune.DONE
    assert device.gains("zn-pid") == model.gains("zn-pid")


REFUSED = {
    "sample_period_us": 0, "hysteresis": -1, "amplitude": 0, "response_counts": 0, "band_min": -32768,
    "band_max": 99, "setpoint": 901, "half_cycle_timeout": autotune.HALF_CYCLE_MAX + 1, "response_timeout": 0,
    "agree_cycles": autotune.AGREE_CYCLES_MAX + 1, "max_cycles": 1, "tolerance": 0, "bias": 1000,
}


@pytest.mark.parametrize("field", REFUSED)
def test_start_refuses_each_bad_field(tuner_module, field: str) -> None:
    good = autotune.Config(50_000, 500, 2, 450, 150, 0, 1023, 0, 100, 900, 3, 80, 600)
    assert good.refusal() is None
    bad = dataclasses.replace(good, **{field: REFUSED[field]})
    model = autotune.Tuner.start(bad, 500)
    device = host.HostTuner(tuner_module, bad, 500)
    assert bad.refusal() is not None
    assert model.status == device.status == autotune.ABORT_CONFIG
    assert device.step(500) == model.step(500) == bad.safe_output


def test_a_start_outside_the_band_aborts(tuner_module) -> None:
    config = autotune.Config(50_000, 500, 2, 450, 150, 0, 1023, 7, 100, 900, 3, 80, 600)
    assert host.HostTuner(tuner_module, config, 950).status == autotune.Tuner.start(config, 950).status \
        == autotune.ABORT_BAND


def _float32_neighbours(value: float) -> tuple[Fraction, Fraction]:
    bits = struct.unpack("<I", struct.pack("<f", value))[0]
    return tuple(Fraction(struct.unpack("<f", struct.pack("<I", bits + step))[0]) for step in (-1, 1))


@pytest.mark.parametrize("seed", range(5))
def test_nearest_float32_is_nearest(seed: int) -> None:
    rng = random.Random(seed)
    for _ in range(2000):
        value = Fraction(rng.randint(1, 2**rng.randint(1, 61)), rng.randint(1, 2**rng.randint(1, 61)))
        found = autotune.nearest_float32(value)
        below, above = _float32_neighbours(found)
        error = abs(Fraction(found) - value)
        assert error <= abs(below - value) and error <= abs(above - value)
        if error in (abs(below - value), abs(above - value)):  # a tie goes to the even mantissa
            assert struct.unpack("<I", struct.pack("<f", found))[0] % 2 == 0


def test_the_rules_are_the_tuning_tools_rules() -> None:
    for controller, ratios in ZIEGLER_NICHOLS.items():
        assert [float(value) for value in autotune.RULES[f"zn-{controller.lower()}"]] == pytest.approx(ratios)
    assert autotune.rule_code("zn-pid") == 0x19030201140D  # pid_autotune.h's PID_AUTOTUNE_RULE_ZN_PID
    for controller, ratios in TYREUS_LUYBEN.items():
        assert [float(value) for value in autotune.RULES[f"tl-{controller.lower()}"]] == pytest.approx(ratios)


def test_the_longest_report_fits(tuner_module) -> None:
    """A done tune with every field at its longest: the C's line is the model's, within PID_AUTOTUNE_REPORT_MAX,
    and parses back."""
    config = autotune.Config(10**9, -32767, 1, 0, 32767, -32768, 32767, 0, -32767, 32767, 1, 1, 1, agree_cycles=8,
                             max_cycles=255, options=3)
    fields = {"status": autotune.DONE, "bias": -32767, "cycles": 255, "agreeing": 8, "period_sum": 8 * 65534,
              "swing_sum": 8 * 65534}
    device = host.HostTuner(tuner_module, config, 0)
    for name, value in fields.items():
        setattr(device._tuner, name, value)
    line = device.report()
    assert line == autotune.Tuner(config, **fields).report()
    assert len(line) <= autotune.REPORT_MAX == tuner_module.lib.PID_AUTOTUNE_REPORT_MAX
    report = autotune.parse_report(line)
    assert report.bias == -32767 and report.ku is not None and report.options == 3


@pytest.mark.parametrize("line, problem", [
    ("", "starts with AT1"),
    ("AT2 s=1", "starts with AT1"),
    ("AT1 s=1 c=2", "lacks the field"),
    ("AT1 s=9 c=1 p=1/1 w=1/1 b=0 d=1 y=0 r=0 o=0 t=1", "status"),
    ("AT1 s=1 c=1 p=1/1 w=1/2 b=0 d=1 y=0 r=0 o=0 t=1", "different cycles"),
    ("AT1 s=1 c=1 p=1/1 w=1/1 b=0 d=1 y=0 r=0 o=0 t=1", "field k"),
    ("AT1 s=0 c=1 p=x/1 w=1/1 b=0 d=1 y=0 r=0 o=0 t=1", "ratio"),
])
def test_a_bad_report_line_is_named(line: str, problem: str) -> None:
    with pytest.raises(ValueError, match=problem):
        autotune.parse_report(line)


def _run(name: str) -> pil.PilRun:
    """The scenario's run, shared with the docs page's measurement in the same session."""
    return autotune_report.run(name)


@pytest.mark.parametrize("name", autotune_report.TUNES)
def test_the_firmware_tunes_itself(name: str) -> None:
    run = _run(name)
    checks = autotune_report.checks(name)
    failed = [f"{check.name}: {check.value:.4g} (bound {check.limit}) {check.detail}" for check in checks
              if not check.passed]
    assert not failed
    names = " ".join(check.name for check in checks)
    assert "exact limit cycle" in names and "identify" in names and "Ms" in names
    assert run.tune_statuses[-1] == autotune.DONE
    # After the tune the loop follows the setpoint with the new gains.
    final_setpoint = run.scenario.setpoints[-1][1]
    assert abs(statistics.mean(run.plant_outputs[-20:]) - final_setpoint) < 5


def _stated_bound(run: pil.PilRun, fault_sample: int) -> tuple[int, int]:
    """The abort the fault must cause, and the sample by which, as docs/autotune.md states them."""
    tune = run.scenario.autotune
    assert tune is not None
    dead_samples = round(run.scenario.plant_model.dead_time / run.scenario.sample_period)
    faults = run.scenario.faults
    if faults.sensor_stuck_at is not None:
        return autotune.ABORT_NO_RESPONSE, fault_sample + tune.config.response_timeout + 1
    if faults.actuator_open_at is not None:
        # The measurement stops following the relay a dead time after a fault in a high half, or at the next
        # switch to high after one in a low half.
        model = autotune.Tuner.start(tune.config, run.measurements[0])
        phases = []
        for reading in run.measurements:
            model.step(reading)
            phases.append(model.high)
        if phases[fault_sample]:
            return autotune.ABORT_NO_RESPONSE, fault_sample + dead_samples + tune.config.response_timeout + 1
        rise = next(index for index in range(fault_sample, len(phases)) if phases[index])
        return autotune.ABORT_NO_RESPONSE, rise + tune.config.response_timeout + 1
    outside = next(index for index, reading in enumerate(run.measurements) if reading > tune.config.band_max
                   or reading < tune.config.band_min) if max(run.measurements) > tune.config.band_max else None
    if outside is not None:
        return autotune.ABORT_BAND, outside
    return autotune.ABORT_TIMEOUT, tune.config.half_cycle_timeout


@pytest.mark.parametrize("name", autotune_report.FAULTS)
def test_a_fault_aborts_into_the_safe_output(name: str) -> None:
    run = _run(name)
    assert all(check.passed for check in autotune_report.checks(name))
    tune = run.scenario.autotune
    assert tune is not None
    faults = run.scenario.faults
    moment = faults.sensor_stuck_at or faults.actuator_open_at or (run.scenario.loads[0][0] if run.scenario.loads
                                                                   else 0.0)
    fault_sample = next(index for index, when in enumerate(run.times) if when >= moment)
    expected, by = _stated_bound(run, fault_sample)
    aborted = autotune_pil.ended_at(run)
    assert run.tune_statuses[aborted] == expected
    assert aborted <= by
    assert set(run.outputs[aborted:]) == {tune.config.safe_output}
    assert autotune.parse_report(run.uart.strip()).status == expected


@pytest.mark.parametrize("name", autotune_report.NOISES)
def test_noise_leaves_kp_steady(name: str) -> None:
    gains = autotune_report.noise_gains(name)
    assert None not in gains and len(gains) == NOISE_RUNS
    assert autotune_report.spread(gains) <= NOISE_CV_MAX


def test_a_noisy_run_equals_the_model() -> None:
    """Under noise too the firmware's outputs are the model's, fed the readings the firmware took."""
    tune = scenario.load(SCENARIOS / "noise_20db.toml")
    run = pil.run(tune, progress=None)
    assert autotune_pil.replay(run).outputs == run.outputs


def test_the_docs_page_shows_todays_measurements() -> None:
    """simavr's counts and the model are deterministic: docs/autotune.md's tables are exactly today's."""
    committed = autotune_report.PAGE.read_text(encoding="utf-8")
    assert autotune_report.page_with_block(committed) == committed, "run `invoke docs` and commit docs/autotune.md"


@pytest.mark.parametrize("table, field", [
    ("rule = \"best\"", "autotune.rule"),
    ("amplitude = 0", "autotune.amplitude"),
    ("response_timeout = 0.0", "autotune.response_timeout"),
    ("tolerance = 2.0", "autotune.tolerance"),
    ("colour = 1", "autotune.colour"),
])
def test_a_bad_autotune_key_is_named(table: str, field: str, tmp_path: Path) -> None:
    text = (SCENARIOS / "fopdt_lag_0_3.toml").read_text()
    key = table.split(" =")[0]
    lines = [line for line in text.splitlines() if not line.startswith(f"{key} =")]
    text = "\n".join(lines).replace("[autotune]", f"[autotune]\n{table}")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as raised:
        scenario.load(path)
    assert raised.value.field == field


def test_autotune_needs_a_run_time_scaling(tmp_path: Path) -> None:
    path = tmp_path / "fixed.toml"
    path.write_text((SCENARIOS / "fopdt_lag_0_3.toml").read_text().replace('scaling = "run-time"\n', ""))
    with pytest.raises(ConfigError) as raised:
        scenario.load(path)
    assert raised.value.field == "pid.scaling"


def test_identify_reads_the_device_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """avrpid identify --kind relay on the serial log of a PIL tune gives the device's own Ku and Pu, and the
    same as on the CSV of the trace within the tune's bound."""
    run = _run("fopdt_lag_0_3")
    log = tmp_path / "serial.log"
    log.write_text("boot\n" + run.uart)
    assert cli.main(["identify", str(log), "--kind", "relay"]) == 0
    printed = capsys.readouterr().out
    report = autotune.parse_report(run.uart.strip())
    assert report.ku is not None
    # The printed values are the report's Ku and Pu: its rationals, evaluated.
    ku_numerator, ku_denominator = (int(part) for part in run.uart.split(" k=")[1].split()[0].split("/"))
    assert f"kc = {ku_numerator / ku_denominator!r}" in printed
    replayed = autotune_pil.replay(run)
    record = autotune_pil.relay_record(run, replayed.tuner.bias)
    trace = tmp_path / "trace.csv"
    trace.write_text("time,output,measurement\n" + "".join(
        f"{float(when)!r},{output:g},{measurement:g}\n" for when, output, measurement in
        zip(record.time, record.output, record.measurement)))
    assert cli.main(["identify", str(trace), "--kind", "relay", "--hysteresis", str(report.hysteresis)]) == 0
    from_csv = capsys.readouterr().out
    kc = float(from_csv.split("kc = ")[1].split()[0])
    assert abs(kc - float(report.ku)) / kc <= autotune_pil.IDENTIFY_TOLERANCE


@pytest.mark.parametrize("line, arguments, message", [
    ("AT1 s=4 c=1 p=0/0 w=0/0 b=489 d=150 y=2 r=500 o=0 t=50000", [], "no-response"),
    ("AT1 s=1 c=3 p=300/3 w=240/3 k=1/2 b=500 d=150 y=2 r=500 o=0 t=50000", ["--hysteresis", "2"], "--hysteresis"),
    ("AT1 s=1 c=3 p=300/3 w=240/3 b=500 d=150 y=2 r=500 o=0 t=50000", [], "field k"),
])
def test_identify_names_a_bad_report(tmp_path: Path, capsys: pytest.CaptureFixture[str], line: str,
                                     arguments: list[str], message: str) -> None:
    log = tmp_path / "serial.log"
    log.write_text(line + "\n")
    assert cli.main(["identify", str(log), "--kind", "relay", *arguments]) == 2
    assert message in capsys.readouterr().err
