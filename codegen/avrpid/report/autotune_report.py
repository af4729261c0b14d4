"""The autotuner's numbers for docs/autotune.md: every tune scenario and fault in the loop, the spread under
noise, and what the module costs, all measured (simavr's counts and the checks of avrpid.tune.autotune_pil).
"""

from __future__ import annotations

import dataclasses
import functools
import re
import statistics
from dataclasses import dataclass
from pathlib import Path

from avrpid import autotune
from avrpid.report import footprint
from avrpid.sim import pil, scenario
from avrpid.targets import avrbuild
from avrpid.targets.paths import FIRMWARE, REPO
from avrpid.tune import autotune_pil

SCENARIOS = FIRMWARE / "scenarios" / "autotune"
TUNES = ("fopdt_lag_0_1", "fopdt_lag_0_3", "fopdt_balanced", "fopdt_delay_5", "second_order", "integrating",
         "fixed_bias", "reverse_acting")
FAULTS = ("fault_stuck_sensor", "fault_open_actuator", "fault_runaway", "fault_slow_plant")
NOISES = ("noise_adc", "noise_20db")
NOISE_RUNS = 10
PAGE = REPO / "docs" / "autotune.md"
BEGIN, END = "<!-- autotune:begin -->", "<!-- autotune:end -->"
_BLOCK = re.compile(rf"(?<={re.escape(BEGIN)}\n).*?(?=^{re.escape(END)}$)", re.DOTALL | re.MULTILINE)


def load(name: str) -> scenario.Scenario:
    return scenario.load(SCENARIOS / f"{name}.toml")


@functools.cache
def run(name: str) -> pil.PilRun:
    """The scenario in the loop, once per process."""
    return pil.run(load(name), progress=None)


@functools.cache
def checks(name: str) -> tuple[pil.Check, ...]:
    return tuple(autotune_pil.evaluate(run(name), autotune_pil.cross_check(run(name))))


@functools.cache
def noise_gains(name: str) -> tuple[float | None, ...]:
    """Kp of the tune under the scenario's noise with seeds 0..NOISE_RUNS − 1 (None: the tune did not finish)."""
    base = load(name)
    assert base.noise is not None
    found = []
    for seed in range(NOISE_RUNS):
        noisy = dataclasses.replace(base, noise=dataclasses.replace(base.noise, seed=seed))
        gains = autotune_pil.tuned_gains(noisy, autotune_pil.replay(pil.run(noisy, progress=None)).tuner)
        found.append(gains.kp if gains is not None else None)
    return tuple(found)


def spread(gains: tuple[float | None, ...]) -> float:
    """The coefficient of variation of Kp over the runs (inf where one did not finish)."""
    if any(value is None for value in gains):
        return float("inf")
    values = [value for value in gains if value is not None]
    return statistics.pstdev(values) / statistics.mean(values)


@dataclass(frozen=True)
class Cost:
    flash: int  # bytes beyond pid_params_from_gains, libgcc helpers included
    flash_budget: int
    state: int  # sizeof(pid_autotune_t)
    config: int  # sizeof(pid_autotune_config_t)
    step_min: int  # pid_autotune_step's cycles over every tune scenario
    step_max: int
    busiest: int  # the busiest sample period's awake cycles over every tune scenario (a hand-over's half)


@functools.cache
def cost() -> Cost:
    floor = next(item for item in footprint.FLASH_FLOORS if item.firmware == footprint.AUTOTUNE_FLOOR)
    row = footprint.measure_floor(floor)
    symbols = avrbuild.symbols(footprint.floor_elf(floor))
    runs = [run(name) for name in TUNES]
    return Cost(row.flash, row.budget, symbols["program_tuner"].size, symbols["program_experiment"].size,
                min(item.step_cycles.minimum for item in runs), max(item.step_cycles.maximum for item in runs),
                max(max(item.busy_cycles) for item in runs))


def _value(name: str, starts: str) -> pil.Check:
    return next(check for check in checks(name) if check.name.startswith(starts))


def _detail(check: pil.Check) -> str:
    return f"{check.detail} ({100 * check.value:.2f} %)"


def tune_table() -> str:
    rows = ["| scenario | plant | rule | done at | Pu: device against the exact limit cycle | a: device against "
            "exact | Ku: device against `identify` | Ms: tuned against the rule's |",
            "|---|---|---|---|---|---|---|---|"]
    for name in TUNES:
        loaded, item = load(name), run(name)
        assert loaded.autotune is not None
        done = autotune_pil.ended_at(item)
        plant = loaded.plant_model
        rows.append(" | ".join([
            f"| [{name}](../firmware/scenarios/autotune/{name}.toml)", plant.describe(),
            loaded.autotune.rule, f"{item.times[done]:.1f} s", _detail(_value(name, "period")),
            _detail(_value(name, "amplitude")), _detail(_value(name, "Ku")), _value(name, "Ms").detail]) + " |")
    return "\n".join(rows)


def fault_table() -> str:
    rows = ["| scenario | fault | abort | sample of the abort | output after it |", "|---|---|---|---|---|"]
    for name in FAULTS:
        loaded, item = load(name), run(name)
        assert loaded.autotune is not None
        aborted = autotune_pil.ended_at(item)
        status = item.tune_statuses[aborted]
        faults = loaded.faults
        fault = (f"sensor stuck at {faults.sensor_stuck_at:g} s" if faults.sensor_stuck_at is not None else
                 f"actuator open at {faults.actuator_open_at:g} s" if faults.actuator_open_at is not None else
                 f"load {loaded.loads[0][1]:+g} at {loaded.loads[0][0]:g} s" if loaded.loads else
                 f"lag of {loaded.plant_model.parameters.get('time_constant', 0):g} s")
        outputs = sorted(set(item.outputs[aborted:]))
        rows.append(f"| [{name}](../firmware/scenarios/autotune/{name}.toml) | {fault} | "
                    f"{autotune.STATUS_NAMES[status]} | {aborted} ({item.times[aborted]:.2f} s) | "
                    f"{', '.join(map(str, outputs))} |")
    return "\n".join(rows)


def noise_table() -> str:
    rows = ["| scenario | noise | runs | Kp: mean | Kp: coefficient of variation |", "|---|---|---|---|---|"]
    for name in NOISES:
        loaded, gains = load(name), noise_gains(name)
        assert loaded.noise is not None
        values = [value for value in gains if value is not None]
        noise = (f"uniform whole counts −{loaded.noise.size:g}..{loaded.noise.size:g}" if loaded.noise.kind == "uniform"
                 else f"Gaussian, σ = {loaded.noise.size:g} counts")
        rows.append(f"| [{name}](../firmware/scenarios/autotune/{name}.toml) | {noise} | {len(values)} of "
                    f"{NOISE_RUNS} done | {statistics.mean(values):.4g} | {100 * spread(gains):.2f} % |")
    return "\n".join(rows)


def cost_table() -> str:
    found = cost()
    met = "met" if found.flash <= found.flash_budget else "NOT met"
    return "\n".join([
        "| ATmega328P -Os | measured | budget |", "|---|---|---|",
        f"| flash, pid_autotune.c beyond pid_params_from_gains (libgcc helpers included) | {found.flash} B | "
        f"<= {found.flash_budget} B, {met} |",
        f"| RAM: the tuner's state, `pid_autotune_t` | {found.state} B | <= 48 B, "
        f"{'met' if found.state <= 48 else 'NOT met'} |",
        f"| RAM or flash: the experiment, `pid_autotune_config_t` | {found.config} B | — |",
        f"| `pid_autotune_step`, cycles per sample over the tune scenarios | {found.step_min}–{found.step_max} | — |",
        f"| the demo's busiest sample (a half of the hand-over, with the ADC and the PWM): awake cycles | "
        f"{found.busiest} ({found.busiest / 16e3:.1f} ms at 16 MHz) | — |",
    ])


def block() -> str:
    return "\n\n".join([tune_table(), fault_table(), noise_table(), cost_table()]) + "\n"


def page_with_block(text: str) -> str:
    if not _BLOCK.search(text):
        raise ValueError(f"docs/autotune.md has no {BEGIN} ... {END} block on lines of their own")
    return _BLOCK.sub(lambda _: block(), text, count=1)


def write_docs(path: Path = PAGE) -> bool:
    text = path.read_text(encoding="utf-8")
    updated = page_with_block(text)
    if updated != text:
        path.write_text(updated, encoding="utf-8")
    return updated != text
