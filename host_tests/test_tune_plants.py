"""Plant files: the loader, its errors, and the sampled models against the plants' analytic step responses."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from avrpid.gen.config import ConfigError
from avrpid.sim import plants, scenario
from avrpid.sim import simulation as sim


@dataclass(frozen=True)
class StepCase:
    name: str
    table: str  # the [plant] table's body
    sample_period: float
    response: Callable[[float], float]  # y(t) for a unit input step applied at t = 0, worked out by hand


def _delayed(response: Callable[[float], float], dead_time: float) -> Callable[[float], float]:
    return lambda t: response(t - dead_time) if t > dead_time else 0.0


STEP_CASES = [
    # K/(τs + 1): y = K(1 − e^(−t/τ)).
    StepCase("fopdt", "type = 'fopdt'\ngain = 2.5\ntime_constant = 0.4", 0.01,
             lambda t: 2.5 * (1 - math.exp(-t / 0.4))),
    # Whole samples of dead time: 0.3 s is 30 samples of 0.01 s, though 0.3/0.01 is not exactly 30 in floating point.
    StepCase("fopdt, whole-sample dead time", "type = 'fopdt'\ngain = 1.0\ntime_constant = 0.5\ndead_time = 0.3",
             0.01, _delayed(lambda t: 1 - math.exp(-t / 0.5), 0.3)),
    # A fractional dead time (2.5 samples) is exact at every sample, not rounded.
    StepCase("fopdt, fractional dead time", "type = 'fopdt'\ngain = 1.0\ntime_constant = 0.5\ndead_time = 0.025",
             0.01, _delayed(lambda t: 1 - math.exp(-t / 0.5), 0.025)),
    # K/((T1 s + 1)(T2 s + 1)): y = K(1 − (T1 e^(−t/T1) − T2 e^(−t/T2))/(T1 − T2)).
    StepCase("sopdt", "type = 'sopdt'\ngain = 3.0\ntime_constants = [0.2, 1.0]\ndead_time = 0.05", 0.02,
             _delayed(lambda t: 3.0 * (1 - (1.0 * math.exp(-t / 1.0) - 0.2 * math.exp(-t / 0.2)) / 0.8), 0.05)),
    # K/s: y = K·t.
    StepCase("integrating", "type = 'integrating'\ngain = 2.0\ndead_time = 0.1", 0.01,
             _delayed(lambda t: 2.0 * t, 0.1)),
    # K/(s(τs + 1)): y = K(t − τ(1 − e^(−t/τ))).
    StepCase("integrating with lag", "type = 'integrating'\ngain = 0.5\ntime_constant = 0.3\ndead_time = 0.013",
             0.01, _delayed(lambda t: 0.5 * (t - 0.3 * (1 - math.exp(-t / 0.3))), 0.013)),
    # ω²/(s² + ω²): y = 1 − cos ωt.
    StepCase("oscillator", "type = 'transfer_function'\nnum = [4.0]\nden = [1.0, 0.0, 4.0]", 0.05,
             lambda t: 1 - math.cos(2.0 * t)),
    # (1 − s)/(s + 1)²: partial fractions 1/s − 1/(s + 1) − 2/(s + 1)², so y = 1 − e^(−t) − 2t·e^(−t).
    StepCase("non-minimum phase", "type = 'transfer_function'\nnum = [-1.0, 1.0]\nden = [1.0, 2.0, 1.0]\n"
             "dead_time = 0.037", 0.01, _delayed(lambda t: 1 - math.exp(-t) - 2 * t * math.exp(-t), 0.037)),
    # 1/(s + 1)³ with a leading zero in num: y = 1 − e^(−t)(1 + t + t²/2).
    StepCase("third-order lag", "type = 'transfer_function'\nnum = [0.0, 1.0]\nden = [1.0, 3.0, 3.0, 1.0]", 0.01,
             lambda t: 1 - math.exp(-t) * (1 + t + t * t / 2)),
]


def _plant(body: str) -> plants.Plant:
    return plants.parse("[plant]\n" + body.replace("'", '"') + "\n")


@pytest.mark.parametrize("case", STEP_CASES, ids=lambda case: case.name)
def test_sampled_plant_equals_the_continuous_step_response_at_every_sample(case: StepCase) -> None:
    sampled = _plant(case.table).sampled(case.sample_period)
    for index in range(1, 300):
        output = sampled.step(1.0)
        assert math.isclose(output, case.response(index * case.sample_period), rel_tol=1e-9, abs_tol=1e-12), index


@pytest.mark.parametrize("case", STEP_CASES, ids=lambda case: case.name)
def test_python_control_model_has_the_plants_frequency_response(case: StepCase) -> None:
    plant = _plant(case.table)
    for omega in (0.3, 1.7, 11.0):
        s = 1j * omega
        expected = sum(c * s**p for p, c in enumerate(reversed(plant.num))) / sum(
            c * s**p for p, c in enumerate(reversed(plant.den)))
        assert complex(plant.transfer_function()(s)) == pytest.approx(expected, rel=1e-12)
        assert complex(plant.state_space_model()(s)) == pytest.approx(expected, rel=1e-9)


def test_dead_time_splits_into_whole_samples_and_a_remainder() -> None:
    fopdt = "type = 'fopdt'\ngain = 1.0\ntime_constant = 1.0\ndead_time = "
    assert _plant(fopdt + "0.3").dead_time_split(0.1) == (3, 0.0)
    samples, remainder = _plant(fopdt + "0.35").dead_time_split(0.1)
    assert samples == 3 and math.isclose(remainder, 0.05)
    assert _plant(fopdt + "0.35").sampled(0.1).dead_time_samples == 3
    assert len(_plant(fopdt + "0.35").sampled(0.1).a_discrete) == 2  # the lag and the previous input


PLANT_ERRORS = [
    ("type = 'fopdt'\ngain = 1.0\ntime_constant = -0.5", "plant.time_constant", "must be > 0"),
    ("type = 'fopdt'\ngain = 1.0", "plant.time_constant", "missing"),
    ("type = 'fopdt'\ngain = 0\ntime_constant = 1.0", "plant.gain", "must not be 0"),
    ("type = 'fopdt'\ngain = 1.0\ntime_constant = 1.0\ndead_time = -0.1", "plant.dead_time", ">= 0"),
    ("type = 'fopdt'\ngain = 1.0\ntime_constant = 1.0\ndamping = 0.5", "plant.damping", "unknown key"),
    ("type = 'fopdt'\ngain = 'one'\ntime_constant = 1.0", "plant.gain", "finite number"),
    ("type = 'fodpt'\ngain = 1.0", "plant.type", "must be one of"),
    ("gain = 1.0", "plant.type", "missing"),
    ("type = 'sopdt'\ngain = 1.0\ntime_constants = [1.0]", "plant.time_constants", "two time constants"),
    ("type = 'sopdt'\ngain = 1.0\ntime_constants = [1.0, 0.0]", "plant.time_constants[1]", "must be > 0"),
    ("type = 'integrating'\ngain = 1.0\ntime_constant = -1.0", "plant.time_constant", ">= 0"),
    ("type = 'transfer_function'\nnum = [1.0, 0.0, 1.0]\nden = [1.0, 1.0]", "plant.num", "improper"),
    ("type = 'transfer_function'\nnum = [1.0, 1.0]\nden = [2.0, 1.0]", "plant.num", "not strictly proper"),
    ("type = 'transfer_function'\nnum = [1.0]\nden = [1.0, 0.0, 0.0]", "plant.den", "2 poles at s = 0"),
    ("type = 'transfer_function'\nnum = [1.0, 0.0]\nden = [1.0, 1.0, 1.0]", "plant.num", "zero at s = 0"),
    ("type = 'transfer_function'\nnum = [0.0]\nden = [1.0, 1.0]", "plant.num", "all zeros"),
    ("type = 'transfer_function'\nnum = 1.0\nden = [1.0, 1.0]", "plant.num", "list of polynomial coefficients"),
]


@pytest.mark.parametrize(("body", "field", "message"), PLANT_ERRORS, ids=[f"{e[1]}-{e[2]}" for e in PLANT_ERRORS])
def test_bad_plant_files_name_the_field_and_the_fix(body: str, field: str, message: str) -> None:
    with pytest.raises(ConfigError) as raised:
        _plant(body)
    assert raised.value.field == field
    assert message in str(raised.value)


def test_a_plant_file_holds_only_a_plant_table() -> None:
    with pytest.raises(ConfigError) as raised:
        plants.parse("[pid]\nkp = 1\n")
    assert raised.value.field == "pid"
    with pytest.raises(ConfigError) as raised:
        plants.parse("")
    assert raised.value.field == "plant"


SCENARIO = textwrap.dedent("""\
    [pid]
    sample_period = 0.01
    kp = 2.0
    ti = 0.1
    [plant]
    {plant}
    [scenario]
    duration = 1.0
    setpoints = [[0.0, 300]]
""")

#: Scenario plant tables in the plant-file format, and the simulation's own builders of the same plants.
BUILT_PLANTS = [
    ("type = 'fopdt'\ngain = 1.5\ntime_constant = 0.5\ndead_time = 0.03",
     lambda period: sim.first_order(1.5, 0.5, period, 0.03)),
    # K·ω²/(s² + 2ζωs + ω²) with K = 2, ω = 4, ζ = 0.5: num 32, den 1, 4, 16.
    ("type = 'transfer_function'\nnum = [32.0]\nden = [1.0, 4.0, 16.0]",
     lambda period: sim.second_order(2.0, 4.0, 0.5, period)),
    ("type = 'integrating'\ngain = 2.0", lambda period: sim.integrator(2.0, period)),
]


@pytest.mark.parametrize(("table", "built"), BUILT_PLANTS, ids=lambda case: case.split("\n")[0]
                         if isinstance(case, str) else "")
def test_a_scenario_plant_steps_as_the_simulation_builds_it(tmp_path: Path, table: str,
                                                            built: Callable[[float], sim.LinearPlant]) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text(SCENARIO.format(plant=table.replace("'", '"')))
    plant, reference = scenario.load(path).plant(), built(0.01)
    assert [plant.step(100.0) for _ in range(100)] == pytest.approx([reference.step(100.0) for _ in range(100)],
                                                                    rel=1e-12, abs=1e-12)


FORMER_KINDS = [
    ("kind = 'first_order'\ngain = 1.0\ntime_constant = 0.5", 'type = "fopdt"'),
    ("kind = 'integrator'\ngain = 2.0", 'type = "integrating"'),
    ("kind = 'second_order'\ngain = 1.0\nnatural_frequency = 4.0\ndamping = 0.5", 'type = "transfer_function"'),
    ("kind = 'oven'\ngain = 1.0", "type = one of 'fopdt'"),
]


@pytest.mark.parametrize(("table", "replacement"), FORMER_KINDS, ids=[case[1] for case in FORMER_KINDS])
def test_a_former_kind_is_refused_with_its_replacement(tmp_path: Path, table: str, replacement: str) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text(SCENARIO.format(plant=table.replace("'", '"')))
    for load in (lambda: _plant(table), lambda: scenario.load(path)):
        with pytest.raises(ConfigError) as raised:
            load()
        assert raised.value.field == "plant.kind" and replacement in str(raised.value)


def test_a_former_kind_in_a_plant_file_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from avrpid import cli

    path = tmp_path / "plant.toml"
    path.write_text('[plant]\nkind = "first_order"\ngain = 1.0\ntime_constant = 0.5\n')
    assert cli.main(["tune", str(path), "--rule", "amigo", "--sample-period", "0.01", "-o",
                     str(tmp_path / "out.toml")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and f"{path}: plant.kind:" in error and 'write type = "fopdt"' in error
    assert sorted(item.name for item in tmp_path.iterdir()) == ["plant.toml"]


def test_a_scenario_refuses_a_fractional_dead_time(tmp_path: Path) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text(SCENARIO.format(plant='type = "fopdt"\ngain = 1.0\ntime_constant = 0.5\ndead_time = 0.015'))
    with pytest.raises(ConfigError) as raised:
        scenario.load(path)
    assert raised.value.field == "plant.dead_time" and "whole number of sample periods" in str(raised.value)


EXAMPLES = sorted((Path(__file__).parents[1] / "examples" / "plants").glob("*.toml"))


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda path: path.stem)
def test_example_plant_files_load_and_sample(path: Path) -> None:
    plant = plants.load(path)
    assert plant.name
    sampled = plant.sampled(0.01)
    outputs = [sampled.step(1.0) for _ in range(1000)]
    # A unit step moves every example the way its gain says, once its dead time has passed.
    assert math.copysign(1.0, outputs[-1]) == math.copysign(1.0, plant.static_gain)
