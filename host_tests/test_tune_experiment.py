"""The virtual Ziegler–Nichols experiment (AVR221 §2.4 with pid.c in the loop) against the sampled loop's
analytic ultimate point, which test_tune_rules.py checks against hand-worked cases."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from avrpid import cli
from avrpid.sim import plants
from avrpid.tune import experiment, loop

PLANTS = {
    "fopdt": 'type = "fopdt"\ngain = 1.0\ntime_constant = 1.0\ndead_time = 0.2',
    "sopdt": 'type = "sopdt"\ngain = 1.0\ntime_constants = [1.0, 0.5]\ndead_time = 0.1',
    "third-order lag": 'type = "transfer_function"\nnum = [1.0]\nden = [1.0, 3.0, 3.0, 1.0]',
}
#: The experiment's Kc and Pc against the analytic ones of the same sampled loop.
AGREEMENT = 0.02


@pytest.mark.parametrize("ratio", [0.001, 0.01, 0.1], ids=lambda ratio: f"T/tau={ratio:g}")
@pytest.mark.parametrize("name", PLANTS)
def test_experiment_finds_the_sampled_loops_ultimate_point(name: str, ratio: float) -> None:
    plant = plants.parse(f"[plant]\n{PLANTS[name]}\n")
    period = ratio * 1.0  # every plant's largest time constant is 1 s
    found = experiment.run(plant, period)
    analytic = loop.ultimate_point(plant.sampled(period))
    assert found.ultimate_gain == pytest.approx(analytic.gain, rel=AGREEMENT)
    assert found.ultimate_period == pytest.approx(analytic.period, rel=AGREEMENT)
    # The bisection ends bracketing Kc: a trial just below decays and one just above grows.
    assert any(trial.grows for trial in found.trials) and not all(trial.grows for trial in found.trials)


def test_tune_with_the_experiment_writes_its_configuration_and_plot(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture) -> None:
    plant = tmp_path / "plant.toml"
    plant.write_text(f"[plant]\n{PLANTS['fopdt']}\n")
    output = tmp_path / "tuned.toml"
    assert cli.main(["tune", str(plant), "--rule", "zn-table", "--controller", "P", "--sample-period", "0.01",
                     "--experiment", "-o", str(output)]) == 0
    err = capsys.readouterr().err
    assert "experiment: trial 1: Kp = " in err
    kc = loop.ultimate_point(plants.load(plant).sampled(0.01)).gain
    # AVR221 Table 2-1, P: Kp = 0.5·Kc.
    assert tomllib.loads(output.read_text())["pid"]["kp"] == pytest.approx(0.5 * kc, rel=AGREEMENT)
    assert "virtual Ziegler–Nichols experiment" in output.read_text().splitlines()[2]
    assert (tmp_path / "tuned.experiment.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(("arguments", "expected"), [
    (["--rule", "amigo", "--experiment"], "--experiment: finds Kc and Pc"),
    (["--rule", "tyreus-luyben", "--controller", "PD", "--experiment"], "--controller PD:"),
    (["--rule", "amigo", "--ms", "1.4"], "--ms: only the migo rule"),
])
def test_experiment_arguments_are_checked_before_it_runs(tmp_path: Path, capsys: pytest.CaptureFixture,
                                                         arguments: list[str], expected: str) -> None:
    plant = tmp_path / "plant.toml"
    plant.write_text(f"[plant]\n{PLANTS['fopdt']}\n")
    assert cli.main(["tune", str(plant), "--sample-period", "0.01", *arguments, "-o",
                     str(tmp_path / "tuned.toml")]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith(f"avrpid: error: {expected}") and "experiment: trial" not in captured.err
    assert sorted(path.name for path in tmp_path.iterdir()) == ["plant.toml"]
