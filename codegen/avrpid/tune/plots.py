"""The figures of ``avrpid margins --plot`` and ``avrpid tune --plot`` (matplotlib, the optional `plot` extra).

Each figure is drawn from a data value (:class:`LoopData`, :class:`TuneData`) built from the same analysis
the text output prints, so what the figure shows can be compared with what the command says.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avrpid.gen.factors import Derived
from avrpid.sim.plants import Plant
from avrpid.tune import analysis, rules
from avrpid.tune.design import Request


@dataclass(frozen=True)
class Series:
    time: np.ndarray
    output: np.ndarray  # y, counts
    control: np.ndarray  # u, counts


@dataclass(frozen=True)
class LoopData:
    setpoint: Series  # the predicted setpoint step
    load: Series  # the predicted load step
    step_size: float
    load_size: float
    output_limits: tuple[int, int]
    frequency: np.ndarray  # rad/s, up to the Nyquist frequency
    sensitivity: np.ndarray  # |S(e^(jωT))| of the sampled loop
    ms: float
    ms_frequency: float
    design_ms: float | None


@dataclass(frozen=True)
class ModelData:
    time: np.ndarray
    plant: np.ndarray  # the plant's unit step response
    model: np.ndarray | None  # the model the rule read, same step (None: the rule reads no model)
    label: str


@dataclass(frozen=True)
class TuneData:
    loop: LoopData
    model: ModelData


def _series(response) -> Series:
    trajectory = response.trajectory
    time = np.arange(len(trajectory.outputs)) * trajectory.sample_period
    return Series(time, np.array(trajectory.outputs), np.array(trajectory.controls))


def loop_data(result: analysis.Analysis, derived: Derived, plant: Plant, design_ms: float | None = None) -> LoopData:
    closed = analysis.quantised_loop(derived, plant)
    frequency = closed.grid()
    sensitivity = np.abs(1.0 / (1.0 + closed.response(frequency)))
    limits = (derived.config.output_min, derived.config.output_max)
    return LoopData(_series(result.step), _series(result.load), result.step_size, result.load_size, limits,
                    frequency, sensitivity, result.margins.ms, result.margins.ms_frequency, design_ms)


def model_step(model: rules.Model, time: np.ndarray) -> np.ndarray:
    """The unit step response of K·e^(−Ls)/((Ts + 1)(T2 s + 1)), or of K·e^(−Ls)/(s(T2 s + 1))."""
    late = np.maximum(time - model.dead_time, 0.0)
    lag = model.second_lag
    if model.integrating:
        return model.gain * (late - lag * -np.expm1(-late / lag)) if lag else model.gain * late
    first = model.time_constant
    if not lag:
        return model.gain * -np.expm1(-late / first)
    if math.isclose(first, lag):
        return model.gain * (1.0 - (1.0 + late / first) * np.exp(-late / first))
    return model.gain * (1.0 - (first * np.exp(-late / first) - lag * np.exp(-late / lag)) / (first - lag))


def tune_data(result: analysis.Analysis, derived: Derived, plant: Plant, request: Request) -> TuneData:
    response = rules.step_response(plant)
    if request.rule in ("zn-table", "tyreus-luyben"):
        model, label = None, f"{request.rule} reads the ultimate point, not a model"
    else:
        keep = request.rule == "simc" and request.controller == "PID"
        read = rules.reduce(plant, request.sample_period, keep_second_lag=keep)
        model, label = model_step(read, response.time), f"{read.method}: {read.describe()}"
    return TuneData(loop_data(result, derived, plant, request.design_ms),
                    ModelData(response.time, response.output, model, label))


def _pyplot():
    import matplotlib  # ImportError without the plot extra: the command notes it and goes on

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as pyplot

    return pyplot


def _draw_loop(axes, data: LoopData) -> None:
    response, control, sensitivity = axes
    for series, size, name in ((data.setpoint, data.step_size, "setpoint step"),
                               (data.load, data.load_size, "load step")):
        response.plot(series.time, series.output, label=f"{name} of {size:g} counts")
        control.step(series.time, series.control, where="post", label=name)
    response.axhline(data.step_size, color="black", linewidth=0.8, linestyle=":")
    response.set_xlabel("time (s)")
    response.set_ylabel("plant output y (counts)")
    response.set_title("predicted responses (linear, sampled loop)")
    response.legend(fontsize=8)
    for level, name in ((data.output_limits[0], "output min"), (data.output_limits[1], "output max")):
        control.axhline(level, color="tab:red", linestyle="--", linewidth=1)
        control.annotate(name, (0, level), fontsize=7, va="bottom", color="tab:red")
    control.set_xlabel("time (s)")
    control.set_ylabel("controller output u (counts)")
    control.set_title("controller output and its limits")
    control.legend(fontsize=8)
    sensitivity.loglog(data.frequency, data.sensitivity, color="tab:blue", label="|S| of the sampled loop")
    sensitivity.axhline(data.ms, color="tab:blue", linestyle=":", linewidth=1)
    sensitivity.plot([data.ms_frequency], [data.ms], "o", color="tab:blue", label=f"Ms = {data.ms:.3f}")
    if data.design_ms is not None:
        sensitivity.axhline(data.design_ms, color="tab:green", linestyle="--", linewidth=1,
                            label=f"design Ms = {data.design_ms:g}")
    sensitivity.set_xlabel("ω (rad/s), up to the Nyquist frequency")
    sensitivity.set_ylabel("|S|")
    sensitivity.set_title("sensitivity")
    sensitivity.legend(fontsize=8)
    for item in axes:
        item.grid(alpha=0.3)


def _save(figure, pyplot, path: Path) -> Path:
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    pyplot.close(figure)
    return path


def margins_figure(data: LoopData, path: Path) -> Path:
    pyplot = _pyplot()
    figure, axes = pyplot.subplots(1, 3, figsize=(15, 4.5))
    _draw_loop(axes, data)
    return _save(figure, pyplot, path)


def tune_figure(data: TuneData, path: Path) -> Path:
    pyplot = _pyplot()
    figure, axes = pyplot.subplots(2, 2, figsize=(12, 8))
    _draw_loop((axes[0][0], axes[0][1], axes[1][0]), data.loop)
    model = axes[1][1]
    model.plot(data.model.time, data.model.plant, color="black", label="plant")
    if data.model.model is not None:
        model.plot(data.model.time, data.model.model, color="tab:orange", linestyle="--", label="model the rule read")
    model.set_xlabel("time (s)")
    model.set_ylabel("unit step response")
    model.set_title(data.model.label, fontsize=8)
    model.legend(fontsize=8)
    model.grid(alpha=0.3)
    return _save(figure, pyplot, path)
