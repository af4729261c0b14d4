"""The command line above the packages: avrpid and python -m avrpid, what each package imports, and the plots
of margins and tune against what the commands print."""

from __future__ import annotations

import re
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from avrpid import cli
from avrpid.sim import plants
from avrpid.tune import analysis, design, plots

REPO = Path(__file__).parents[1]
EXAMPLES = REPO / "examples" / "plants"
#: A figure below this many bytes is blank; above the other, something drew far too much.
PNG_BYTES = (20_000, 2_000_000)


def test_python_m_avrpid_is_the_avrpid_command() -> None:
    by_module = subprocess.run([sys.executable, "-m", "avrpid", "--help"], capture_output=True, text=True, check=True)
    by_script = subprocess.run(["avrpid", "--help"], capture_output=True, text=True, check=True)
    assert by_module.stdout == by_script.stdout
    assert all(command in by_module.stdout for command in ("gen", "check", "tune", "margins", "identify"))


def test_the_generator_imports_nothing_of_the_other_packages() -> None:
    probe = ("import sys, pkgutil, importlib, avrpid.gen; "
             "[importlib.import_module(f'avrpid.gen.{module.name}') for module in pkgutil.iter_modules("
             "avrpid.gen.__path__)]; import avrpid.gen.cli; avrpid.gen.cli.parser(); "
             "print(sorted(name for name in sys.modules if name.startswith(('avrpid.tune', 'avrpid.sim', "
             "'avrpid.targets', 'avrpid.report', 'avrpid.cli'))))")
    loaded = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert loaded.strip() == "[]"


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def _assert_sane_png(path: Path) -> None:
    width, height = _png_size(path)
    assert width >= 800 and height >= 400
    assert PNG_BYTES[0] <= path.stat().st_size <= PNG_BYTES[1]


def _number(pattern: str, text: str) -> float:
    found = re.search(pattern, text)
    assert found, f"{pattern!r} not in {text!r}"
    return float(found.group(1))


def _assert_data_is_what_was_printed(data: plots.LoopData, printed: str) -> None:
    assert f"Ms = {data.ms:.3f}" in printed
    # The |S| curve peaks at the printed Ms (the grid cannot exceed the refined maximum).
    assert data.sensitivity.max() <= data.ms * (1 + 1e-9)
    assert data.sensitivity.max() == pytest.approx(data.ms, rel=2e-3)
    overshoot = 100 * (data.setpoint.output.max() - data.step_size) / data.step_size
    assert f"overshoot {max(overshoot, 0.0):.1f} %" in printed
    assert _number(r"peak deviation ([\d.e+-]+) counts", printed) == pytest.approx(np.abs(data.load.output).max(),
                                                                                   rel=1e-3)


CASES = [("heater", "amigo", "PID", 0.5), ("tank_level", "migo", "PI", 0.05), ("inverse_response", "simc", "PI", 0.01)]


@pytest.mark.parametrize(("plant", "rule", "controller", "period"), CASES, ids=lambda value: str(value))
def test_margins_plot_draws_what_margins_prints(tmp_path: Path, capsys: pytest.CaptureFixture, plant: str,
                                                rule: str, controller: str, period: float) -> None:
    plant_path, tuned, figure = EXAMPLES / f"{plant}.toml", tmp_path / "tuned.toml", tmp_path / "margins.png"
    assert cli.main(["tune", str(plant_path), "--rule", rule, "--controller", controller, "--sample-period",
                     str(period), "-o", str(tuned)]) == 0
    capsys.readouterr()
    assert cli.main(["margins", str(tuned), str(plant_path), "--plot", str(figure)]) == 0
    printed = capsys.readouterr().out
    _assert_sane_png(figure)
    derived = design.derive(tuned.read_text(), tuned.as_posix())
    loaded = plants.load(plant_path)
    data = plots.loop_data(analysis.analyse(derived, loaded, 100.0, 100.0), derived, loaded)
    _assert_data_is_what_was_printed(data, printed)
    assert data.output_limits == (derived.config.output_min, derived.config.output_max)


@pytest.mark.parametrize(("plant", "rule", "controller", "period"), CASES, ids=lambda value: str(value))
def test_tune_plot_shows_the_model_the_rule_read(tmp_path: Path, capsys: pytest.CaptureFixture, plant: str,
                                                 rule: str, controller: str, period: float) -> None:
    plant_path, tuned, figure = EXAMPLES / f"{plant}.toml", tmp_path / "tuned.toml", tmp_path / "tuned.png"
    assert cli.main(["tune", str(plant_path), "--rule", rule, "--controller", controller, "--sample-period",
                     str(period), "-o", str(tuned), "--plot", str(figure)]) == 0
    printed = capsys.readouterr().out
    _assert_sane_png(figure)
    derived = design.derive(tuned.read_text(), tuned.as_posix())
    loaded = plants.load(plant_path)
    request = design.Request(rule, controller, period)
    data = plots.tune_data(analysis.analyse(derived, loaded, 100.0, 100.0), derived, loaded, request)
    _assert_data_is_what_was_printed(data.loop, printed)
    assert data.loop.design_ms == request.design_ms
    # The model drawn is the one the configuration's comment records.
    assert data.model.model is not None
    assert data.model.label.split(": ", 1)[1] in tuned.read_text().splitlines()[2]
    # The plant's step response settles at its static gain; the model's at the same gain.
    assert data.model.plant[-1] == pytest.approx(loaded.static_gain, rel=1e-3) or loaded.integrators
    assert data.model.model[-1] == pytest.approx(data.model.plant[-1], rel=1e-3) or loaded.integrators


def test_a_plot_may_not_overwrite_an_input(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    plant = tmp_path / "plant.toml"
    plant.write_bytes((EXAMPLES / "heater.toml").read_bytes())
    assert cli.main(["tune", str(plant), "--rule", "amigo", "--sample-period", "0.5", "--plot", str(plant)]) == 2
    assert capsys.readouterr().err.startswith(f"avrpid: error: --plot {plant}: is the plant file itself")
    assert plant.read_bytes() == (EXAMPLES / "heater.toml").read_bytes()
