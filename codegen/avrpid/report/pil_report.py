"""Run PIL scenarios with their cross-check, reference loops and bounds, and summarise them."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from avrpid.sim import pil, scenario
from avrpid.targets.paths import FIRMWARE, REPORTS
from avrpid.tune import autotune_pil

SCENARIOS = FIRMWARE / "scenarios"


@dataclass(frozen=True)
class ScenarioResult:
    scenario: scenario.Scenario
    run: pil.PilRun
    cross: pil.CrossCheck
    references: pil.References | None  # None for a cascade or a tune, which are checked against the host
    checks: list[pil.Check]

    @property
    def passed(self) -> bool:
        return all(check.passed for check in self.checks)


def default_scenarios() -> list[Path]:
    return sorted(SCENARIOS.glob("*.toml"))


def run_scenario(path: Path, progress: TextIO | None = sys.stderr) -> ScenarioResult:
    loaded = scenario.load(path)
    run = pil.run(loaded, progress)
    if loaded.autotune is not None:
        host_check = autotune_pil.cross_check(run)
        return ScenarioResult(loaded, run, host_check, None, autotune_pil.evaluate(run, host_check))
    cross = pil.cross_check(run)
    if loaded.outer is not None:
        return ScenarioResult(loaded, run, cross, None, pil.evaluate_cascade(run, cross, pil.cross_check_outer(run)))
    references = pil.references(run)
    return ScenarioResult(loaded, run, cross, references, pil.evaluate(run, cross, references))


def run_all(paths: Iterable[Path], progress: TextIO | None = sys.stderr) -> list[ScenarioResult]:
    return [run_scenario(path, progress) for path in paths]


def summary(results: list[ScenarioResult]) -> str:
    lines = []
    for result in results:
        run = result.run
        lines.append(
            f"{'PASS' if result.passed else 'FAIL'} {result.scenario.name}: {len(run.outputs)} samples, "
            f"{result.cross.describe(run)}; CPU load {100 * run.cpu_load:.2f} % "
            f"({max(run.busy_cycles, default=0)} of {run.period_cycles} cycles), "
            f"{'pid_autotune_step' if result.scenario.autotune is not None else 'pid_step'} "
            f"{run.step_cycles.minimum}-{run.step_cycles.maximum} cycles, {run.overruns} missed samples; "
            f"{run.scenario.duration:g} s simulated in {run.wall_seconds:.2f} s ({run.realtime_factor:.0f}x real time)")
        lines += [check_line(check) for check in result.checks]
    return "\n".join(lines)


def check_line(check: pil.Check) -> str:
    bound = f"bound {check.limit:g}" if check.limit is not None else "not checked: no bound stated"
    return (f"     {'ok  ' if check.passed else 'FAIL'} {check.name}: {check.value:.4g} ({bound})"
            f"{' ' + check.detail if check.detail else ''}")


def write_json(results: list[ScenarioResult]) -> Path:
    REPORTS.mkdir(parents=True, exist_ok=True)
    path = REPORTS / "pil.json"
    path.write_text(json.dumps([{
        "scenario": result.scenario.name,
        "passed": result.passed,
        "samples": len(result.run.outputs),
        "cross_check": result.cross.describe(result.run),
        "cpu_load": result.run.cpu_load,
        "busiest_period_cycles": max(result.run.busy_cycles, default=0),
        "period_cycles": result.run.period_cycles,
        "pid_step_cycles": {"min": result.run.step_cycles.minimum, "max": result.run.step_cycles.maximum},
        "missed_samples": result.run.overruns,
        "realtime_factor": result.run.realtime_factor,
        "checks": [{"name": check.name, "value": check.value, "bound": check.limit, "checked": check.checked,
                    "passed": check.passed}
                   for check in result.checks],
    } for result in results], indent=2, default=str) + "\n")
    return path
