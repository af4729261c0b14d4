"""avrpid identify on simulated records: FOPDT step fits with 1-count quantisation and with noise, and relay
experiments against the exact limit cycle of FOPDT plants."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy import optimize

from avrpid import cli
from avrpid.sim import plants


@dataclass(frozen=True)
class Fopdt:
    gain: float
    time_constant: float
    dead_time: float

    def sampled(self, period: float):
        return plants.parse(f"[plant]\ntype = \"fopdt\"\ngain = {self.gain}\ntime_constant = {self.time_constant}\n"
                            f"dead_time = {self.dead_time}\n").sampled(period)


def _write(path: Path, time: np.ndarray, output: np.ndarray, measurement: np.ndarray) -> Path:
    rows = "".join(f"{float(t)!r},{float(u)!r},{float(y)!r}\n" for t, u, y in zip(time, output, measurement))
    path.write_text("time,output,measurement\n" + rows)
    return path


def step_record(path: Path, plant: Fopdt, period: float, noise_db: float | None, seed: int = 7) -> Path:
    """A step of the output from 100 to 600 counts at 1 s, the plant at rest at 100 before it; the
    measurement rounded to counts, with white noise at ``noise_db`` of signal-to-noise ratio if given."""
    sampled = plant.sampled(period)
    count = round((1.0 + 8 * (plant.time_constant + plant.dead_time)) / period)
    time = np.arange(count) * period
    output = np.where(time < 1.0, 100.0, 600.0)
    response = []
    for value in output:
        response.append(sampled.output)
        sampled.step(value - 100.0)
    response = np.array(response)
    if noise_db is not None:
        # SNR = signal power / noise power, the signal being the response's deviation from rest.
        sigma = math.sqrt(np.mean(response**2)) / 10 ** (noise_db / 20)
        response = response + np.random.default_rng(seed).normal(0.0, sigma, count)
    return _write(path, time, output, np.round(response + plant.gain * 100.0))


STEP_PLANTS = [Fopdt(1.5, 2.0, 0.5), Fopdt(0.8, 10.0, 3.7), Fopdt(2.0, 0.5, 1.2), Fopdt(-1.2, 3.0, 0.33)]


def _identified(path: Path) -> dict[str, float]:
    plant = plants.load(path)
    return {"gain": plant.parameters["gain"], "time_constant": plant.parameters["time_constant"],
            "dead_time": plant.parameters.get("dead_time", 0.0)}


@pytest.mark.parametrize(("noise_db", "tolerance"), [(None, 0.05), (20.0, 0.10)], ids=["quantised", "20 dB SNR"])
@pytest.mark.parametrize("plant", STEP_PLANTS, ids=str)
def test_step_fit_recovers_the_fopdt(tmp_path: Path, capsys: pytest.CaptureFixture, plant: Fopdt,
                                     noise_db: float | None, tolerance: float) -> None:
    # A thousand samples per time constant: at 20 dB the dead time needs that many to resolve to 10 %.
    data = step_record(tmp_path / "step.csv", plant, plant.time_constant / 1000, noise_db)
    output = tmp_path / "plant.toml"
    assert cli.main(["identify", str(data), "--kind", "step", "-o", str(output)]) == 0
    identified = _identified(output)
    assert identified["gain"] == pytest.approx(plant.gain, rel=tolerance)
    assert identified["time_constant"] == pytest.approx(plant.time_constant, rel=tolerance)
    assert identified["dead_time"] == pytest.approx(plant.dead_time, rel=tolerance)
    err = capsys.readouterr().err
    assert "identify: two-point start" in err and "RMS residual" in err
    assert (tmp_path / "plant.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "RMS residual" in output.read_text().splitlines()[1]


def relay_record(path: Path, plant: Fopdt, high: float, low: float, hysteresis: float, cycles: int = 12) -> Path:
    """A relay feedback experiment around setpoint 0 from rest: the output is `high` while the rounded
    measurement is below −H, `low` once it is above +H, unchanged in between; 20 samples at rest first."""
    period = min(plant.time_constant, plant.dead_time) / 200
    sampled = plant.sampled(period)
    count = 20 + round(cycles * 4 * (plant.time_constant + plant.dead_time) / period)
    output, measurement, relay = [], [], high
    for index in range(count):
        reading = round(sampled.output)
        if index >= 20:
            relay = high if -reading > hysteresis else low if -reading < -hysteresis else relay
        value = relay if index >= 20 else 0.0
        output.append(value)
        measurement.append(reading)
        sampled.step(value)
    return _write(path, np.arange(count) * period, np.array(output), np.array(measurement, dtype=float))


def exact_limit_cycle(plant: Fopdt, d: float, hysteresis: float) -> tuple[float, float]:
    """Amplitude a and period of the symmetric relay's limit cycle on K·e^(−Ls)/(Ts + 1), exactly.

    With the half period h, the plant input is +d from L to L + h and y rises from −a to a:
    a = Kd − (a + Kd)·e^(−h/T), so a = Kd·tanh(h/2T). The relay switched at t = 0, when y fell through −H
    while the input was still −d (since L − h): −H = −Kd + (a + Kd)·e^(−(h − L)/T), which with
    a + Kd = 2Kd/(1 + e^(−h/T)) gives 2Kd·e^(−(h − L)/T)/(1 + e^(−h/T)) = Kd − H, solved for h > L.
    """
    k, t, dead = plant.gain, plant.time_constant, plant.dead_time

    def balance(half: float) -> float:
        return 2 * k * d * math.exp(-(half - dead) / t) / (1 + math.exp(-half / t)) - (k * d - hysteresis)

    half = optimize.brentq(balance, dead, dead + 50 * t)
    return k * d * math.tanh(half / (2 * t)), 2 * half


RELAY_RATIOS = (0.1, 0.3, 1.0, 2.0, 5.0)


def _relay_output(capsys: pytest.CaptureFixture, *arguments: str) -> dict[str, float]:
    assert cli.main(["identify", *arguments]) == 0
    out = capsys.readouterr().out
    values = dict(line.split(" = ") for line in out.splitlines() if line.startswith(("kc", "pc")))
    return {key: float(value) for key, value in values.items()}


@pytest.mark.parametrize("hysteresis", [0.0, 20.0])
@pytest.mark.parametrize("ratio", RELAY_RATIOS)
def test_relay_ku_and_pu_match_the_exact_limit_cycle(tmp_path: Path, capsys: pytest.CaptureFixture, ratio: float,
                                                     hysteresis: float) -> None:
    plant, d = Fopdt(2.0, 1.0, ratio), 500.0
    data = relay_record(tmp_path / "relay.csv", plant, d, -d, hysteresis)
    result = _relay_output(capsys, str(data), "--kind", "relay", "--hysteresis", str(hysteresis))
    amplitude, period = exact_limit_cycle(plant, d, hysteresis)
    # Ku = 4d/(π·√(a² − H²)) of the exact limit cycle's amplitude; Pu its period.
    assert result["kc"] == pytest.approx(4 * d / (math.pi * math.sqrt(amplitude**2 - hysteresis**2)), rel=0.03)
    assert result["pc"] == pytest.approx(period, rel=0.03)


@pytest.mark.parametrize("ratio", RELAY_RATIOS[:3])
def test_an_asymmetric_relay_gives_the_gain_and_an_fopdt(tmp_path: Path, ratio: float) -> None:
    plant = Fopdt(2.0, 1.0, ratio)
    data = relay_record(tmp_path / "relay.csv", plant, 600.0, -400.0, 0.0)
    output = tmp_path / "plant.toml"
    assert cli.main(["identify", str(data), "--kind", "relay", "-o", str(output)]) == 0
    identified = _identified(output)
    # The static gain is the ratio of the mean deviations over whole cycles: exact for a linear plant.
    assert identified["gain"] == pytest.approx(plant.gain, rel=0.01)
    # T and L come through the describing function's (Ku, Pu), whose bias docs/tuning.md states: the
    # measured T is 16 % short at these L/T, the dead time within 5 %.
    assert identified["time_constant"] == pytest.approx(plant.time_constant, rel=0.2)
    assert identified["dead_time"] == pytest.approx(plant.dead_time, rel=0.05)


# (CSV text or None for a simulated step, arguments after the data file, start of the error after "avrpid: error: ")
IDENTIFY_ERRORS = [
    ("t,u,y\n0,0,0\n", ["--kind", "step"], "{data}: header: no column time, output, measurement"),
    ("time,output,measurement\n" + "".join(f"{i},1,x\n" for i in range(12)), ["--kind", "step"], "{data}: row 2:"),
    ("time,output,measurement\n" + "".join(f"{i % 5},1,1\n" for i in range(12)), ["--kind", "step"],
     "{data}: row 7: time does not increase"),
    ("time,output,measurement\n" + "".join(f"{i},{i % 2},1\n" for i in range(12)), ["--kind", "step"],
     "{data}: output: steps 11 times"),
    ("time,output,measurement\n" + "".join(f"{i},1,1\n" for i in range(3)), ["--kind", "step"], "{data}: rows: 3"),
    (None, ["--kind", "step", "--hysteresis", "2"], "--hysteresis: only a relay record has it"),
    (None, ["--kind", "step", "-o", "{data}"], "-o {data}: is the data file itself"),
    (None, ["--kind", "relay"], "{data}: rows: 0 relay cycles"),
]


@pytest.mark.parametrize(("text", "arguments", "expected"), IDENTIFY_ERRORS, ids=[e[2][:30] for e in IDENTIFY_ERRORS])
def test_bad_records_are_one_line_exit_2_and_nothing_written(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                             text: str | None, arguments: list[str],
                                                             expected: str) -> None:
    data = tmp_path / "data.csv"
    if text is None:
        step_record(data, Fopdt(1.0, 1.0, 0.2), 0.05, None)
    else:
        data.write_text(text)
    before = data.read_bytes()
    names = {"data": str(data)}
    assert cli.main(["identify", str(data), *[argument.format(**names) for argument in arguments]]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("avrpid: error: " + expected.format(**names))
    assert data.read_bytes() == before and sorted(path.name for path in tmp_path.iterdir()) == ["data.csv"]


def test_a_symmetric_relay_gives_no_plant_file(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    data = relay_record(tmp_path / "relay.csv", Fopdt(2.0, 1.0, 0.5), 500.0, -500.0, 0.0)
    assert cli.main(["identify", str(data), "--kind", "relay", "-o", str(tmp_path / "plant.toml")]) == 2
    assert "no plant gain, so no plant file" in capsys.readouterr().err
    assert not (tmp_path / "plant.toml").exists()
