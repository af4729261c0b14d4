"""Step-response figures (matplotlib, the optional `plot` extra)."""

from __future__ import annotations

from pathlib import Path

from avrpid.report.pil_report import ScenarioResult
from avrpid.sim import simulation as sim
from avrpid.sim import windup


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
    if refs is not None:
        ideal_times = _times(refs.ideal)
        response.step(ideal_times, refs.ideal.setpoints, where="post", color="black", linewidth=1, label="setpoint")
        response.plot(ideal_times, refs.ideal.outputs, color="tab:gray", linewidth=2.5, alpha=0.6,
                      label="ideal loop (float PID, exact measurement)")
        response.plot(_times(refs.fixed_point), refs.fixed_point.outputs, color="tab:blue", linewidth=1.2,
                      label="host fixed point (pid.c via cffi)")
    else:  # a cascade or a tune, checked against the host's replay of the firmware's own readings
        response.step(run.times, run.setpoints, where="post", color="black", linewidth=1, label="setpoint")
    response.plot(run.times, run.plant_outputs, color="tab:red", linewidth=1, linestyle="--",
                  label="PIL (firmware in simavr)")
    response.set_ylabel("plant output y (counts)")
    response.legend(loc="lower right", fontsize=8)
    response.grid(alpha=0.3)
    text = "\n".join(f"{'✓' if check.passed else '✗'} {check.name}: {check.value:.3g}"
                     + (f" (≤ {check.limit:g})" if check.limit is not None else " (not checked)")
                     for check in result.checks)
    response.text(0.01, 0.99, text, transform=response.transAxes, fontsize=6.5, va="top", family="monospace",
                  bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "lightgray"})

    if refs is not None:
        control.step(_times(refs.fixed_point), refs.fixed_point.controls, where="post", color="tab:blue",
                     linewidth=1.2, label="host fixed point")
    else:
        control.step(run.times, result.cross.host_outputs, where="post", color="tab:blue", linewidth=1.2,
                     label="host replay of the firmware's readings")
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


def anti_windup_figure(path: Path) -> Path:
    """avrpid.windup's demonstration: the three treatments after a saturating load, side by side."""
    pyplot = _pyplot()
    runs, removal = windup.demonstration()
    figure, (response, control) = pyplot.subplots(2, 1, figsize=(10, 6), sharex=True)
    colours = {windup.AVR221: "tab:orange", windup.CONDITIONAL: "tab:blue", windup.BACK_CALCULATION: "tab:green"}
    for name, trajectory in runs.items():
        overshoot = windup.overshoot_after(trajectory, removal)
        response.plot(_times(trajectory), trajectory.outputs, color=colours[name],
                      label=f"{name}: overshoot {overshoot:.0f} counts")
        control.step(_times(trajectory), trajectory.controls, where="post", color=colours[name])
    reference = next(iter(runs.values()))
    response.step(_times(reference), reference.setpoints, where="post", color="black", linewidth=1, label="setpoint")
    for moment in windup.LOAD_WINDOW:
        response.axvline(moment, color="gray", linestyle=":", linewidth=1)
    response.set_ylabel("plant output y (counts)")
    response.legend(fontsize=8)
    response.grid(alpha=0.3)
    control.set_ylabel("u (counts)")
    control.set_xlabel("time (s)")
    control.grid(alpha=0.3)
    figure.suptitle(f"{windup.DEMONSTRATION_TITLE}\na load of {windup.DEMONSTRATION_LOAD:g} counts "
                    f"from {windup.LOAD_WINDOW[0]:g} s to {windup.LOAD_WINDOW[1]:g} s holds the output at its limit")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    pyplot.close(figure)
    return path
