"""Step-response figures (matplotlib, the optional `plot` extra)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from . import model, pil
from . import simulation as sim
from .pil_report import ScenarioResult


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise RuntimeError("plots need matplotlib: pip install -e '.[plot]'") from None
    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as pyplot

    return pyplot


def _times(trajectory: sim.Trajectory) -> list[float]:
    return [index * trajectory.sample_period for index in range(len(trajectory.outputs))]


def scenario_figure(result: ScenarioResult, path: Path) -> Path:
    """Setpoint, ideal float loop, host fixed-point loop and PIL; the control with its limits; the metrics."""
    pyplot = _pyplot()
    run, refs, limits = result.run, result.references, result.scenario.derived.config
    figure, (response, control) = pyplot.subplots(2, 1, figsize=(10, 7), sharex=True,
                                                  gridspec_kw={"height_ratios": [3, 2]})
    ideal_times = _times(refs.ideal)
    response.step(ideal_times, refs.ideal.setpoints, where="post", color="black", linewidth=1, label="setpoint")
    response.plot(ideal_times, refs.ideal.outputs, color="tab:gray", linewidth=2.5, alpha=0.6,
                  label="ideal loop (float PID, exact measurement)")
    response.plot(_times(refs.fixed_point), refs.fixed_point.outputs, color="tab:blue", linewidth=1.2,
                  label="host fixed point (pid.c via cffi)")
    response.plot(run.times, run.plant_outputs, color="tab:red", linewidth=1, linestyle="--",
                  label="PIL (firmware in simavr)")
    response.set_ylabel("plant output y (counts)")
    response.legend(loc="lower right", fontsize=8)
    response.grid(alpha=0.3)
    text = "\n".join(f"{'✓' if check.passed else '✗'} {check.name}: {check.value:.3g}"
                     + (f" (≤ {check.limit:g})" if check.limit != float("inf") else "")
                     for check in result.checks)
    response.text(0.01, 0.99, text, transform=response.transAxes, fontsize=6.5, va="top", family="monospace",
                  bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "lightgray"})

    control.step(_times(refs.fixed_point), refs.fixed_point.controls, where="post", color="tab:blue",
                 linewidth=1.2, label="host fixed point")
    control.step(run.times, run.outputs, where="post", color="tab:red", linewidth=1, linestyle="--",
                 label="PIL (OCR1A)")
    for level, name in ((limits.output_min, "output min"), (limits.output_max, "output max")):
        control.axhline(level, color="black", linestyle=":", linewidth=1)
        control.annotate(name, (0, level), fontsize=7, va="bottom")
    control.set_xlabel("time (s)")
    control.set_ylabel("controller output u (counts)")
    control.legend(loc="lower right", fontsize=8)
    control.grid(alpha=0.3)
    status = "PASS" if result.passed else "FAIL"
    figure.suptitle(f"{result.scenario.name}: {status}; T = {result.scenario.sample_period * 1e3:g} ms, "
                    f"{result.scenario.plant_kind.replace('_', '-')} plant")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=100)
    pyplot.close(figure)
    return path


def integral_limit_figure(result: ScenarioResult, path: Path) -> Path:
    """The scenario on the host with the default integral limit and with AVR221's effectively unbounded one.

    The core's protection against windup is the integral limit tied to the
    output range; this shows the loop with and without it.
    """
    pyplot = _pyplot()
    loaded = result.scenario
    setpoints = loaded.sampled(loaded.setpoint_at)
    figure, (response, control) = pyplot.subplots(2, 1, figsize=(10, 6), sharex=True)
    cases = (("integral limited to the output range (default)", result.references.fixed_point, "tab:blue"),
             ("AVR221-sized integral limit", pil.host_loop(result.run, dataclasses.replace(
                 loaded.derived.params, max_i_term=model.MAX_I_TERM_LIMIT)), "tab:orange"))
    for label, trajectory, colour in cases:
        response.plot(_times(trajectory), trajectory.outputs, color=colour, label=label)
        control.step(_times(trajectory), trajectory.controls, where="post", color=colour)
    times = [index * loaded.sample_period for index in range(loaded.samples)]
    response.step(times, setpoints, where="post", color="black", linewidth=1, label="setpoint")
    response.plot(result.run.times, result.run.plant_outputs, color="tab:red", linestyle="--", linewidth=1,
                  label="PIL, default limit")
    for moment, level in loaded.loads:
        response.axvline(moment, color="gray", linestyle=":", linewidth=1)
        response.annotate(f"load {level:g}", (moment, 0), fontsize=7, rotation=90, va="bottom")
    response.set_ylabel("plant output y (counts)")
    response.legend(fontsize=8)
    response.grid(alpha=0.3)
    control.set_ylabel("u (counts)")
    control.set_xlabel("time (s)")
    control.grid(alpha=0.3)
    figure.suptitle(f"{loaded.name}: windup protection on and off")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    pyplot.close(figure)
    return path
