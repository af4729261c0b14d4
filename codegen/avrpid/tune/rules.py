"""Tuning rules: from a plant (or its ultimate point) to the gains of a configuration.

Two families. ``zn-table`` and ``tyreus-luyben`` read the ultimate gain Kc and period Pc of the sampled
loop (loop.ultimate_point), exact for the loop as it runs. ``amigo``, ``simc`` and ``lambda`` read a
first-order-plus-dead-time model K·e^(−Ls)/(Ts + 1), or K·e^(−Ls)/s for an integrating plant, which
:func:`reduce` obtains from any plant by Skogestad's half rule; the dead time it reports includes
half a sample period for the zero-order hold. docs/tuning.md gives every formula and its source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from avrpid.gen.config import ZIEGLER_NICHOLS, ConfigError
from avrpid.sim.plants import Plant

#: Tyreus & Luyben (1992): controller -> (Kp / Kc, Ti / Pc, Td / Pc).
TYREUS_LUYBEN: dict[str, tuple[float, float, float]] = {
    "PI": (1 / 3.2, 2.2, 0.0),
    "PID": (1 / 2.2, 2.2, 1 / 6.3),
}
#: AMIGO's rules hold for a continuous controller; sampled, they keep Ms near their 1.4 only while the
#: dead time spans this many sample periods (below it the hold's delay dominates the loop).
AMIGO_MIN_DEAD_TIME_SAMPLES = 5
#: A root whose imaginary part is below this fraction of its magnitude is real.
REAL_TOLERANCE = 1e-3
#: Roots closer than this many times eps^(1/m) of their magnitude may be one m-fold root (numpy scatters
#: them by about twice that); the rebuilt polynomial decides.
SCATTER_ALLOWANCE = 8.0
#: A merged root is kept when every rebuilt coefficient is within this fraction of the sum of the
#: magnitudes of the products that form it.
REBUILD_TOLERANCE = 1e-9
#: The step response the fit reads: this many points, over this many of the slowest mode's time constants.
STEP_POINTS = 20001
SETTLING_TIME_CONSTANTS = 12.0
#: AMIGO's setpoint weight: b = 0 up to this normalised dead time τ = L/(L + T), 1 above.
AMIGO_WEIGHT_SWITCH = 0.5


class UsageError(ValueError):
    """A command-line problem: the message starts with the argument and says the fix."""


@dataclass(frozen=True)
class Gains:
    """Standard-form gains Kp, Ti, Td (None: no such action), the setpoint weight b and the filter N."""

    kp: float
    ti: float | None = None
    td: float | None = None
    b: float | None = None  # None: the rule does not prescribe it (pid.c's default 1)
    n: float | None = None
    note: str = ""  # what the rule read, for the configuration's header comment


@dataclass(frozen=True)
class Model:
    """What the model-based rules read: K·e^(−Ls)/((T s + 1)(T2 s + 1)), or K·e^(−Ls)/(s(T2 s + 1))."""

    gain: float  # K; counts/s per output count when integrating
    time_constant: float  # T (math.inf when integrating)
    dead_time: float  # L, effective: the plant's, the half rule's share and T_sample/2
    second_lag: float = 0.0  # T2 for the rules with a second-order variant (SIMC PID); 0 = not kept
    derivation: str = ""
    sample_period: float = 0.0  # the hold's T/2 is part of dead_time
    method: str = ""  # "half rule" or "step-response fit"

    @property
    def plant_dead_time(self) -> float:
        """The dead time without the hold's share: the plant's own, and what the half rule added."""
        return self.dead_time - self.sample_period / 2

    @property
    def integrating(self) -> bool:
        return math.isinf(self.time_constant)

    @property
    def normalised_dead_time(self) -> float:
        """τ = L/(L + T): 0 for an integrating plant, 1 for pure dead time."""
        return 0.0 if self.integrating else self.dead_time / (self.dead_time + self.time_constant)

    def describe(self) -> str:
        lag = "integrating" if self.integrating else f"T = {self.time_constant:.6g} s"
        second = f", T2 = {self.second_lag:.6g} s" if self.second_lag else ""
        return f"K = {self.gain:.6g}, {lag}{second}, L = {self.dead_time:.6g} s"


def grouped_roots(coefficients: tuple[float, ...]) -> list[tuple[complex, int]]:
    """The polynomial's roots, each with its multiplicity, largest magnitude first.

    numpy's root finder returns an m-fold root as m roots scattered by about eps^(1/m) of its magnitude
    (1e-3 for five equal lags, 1e-2 for eight), complex ones among them. Roots that close are tried as
    one root at their mean, which a multiple root's cluster gives to within rounding, and kept as one
    only if the polynomial rebuilt from it equals the given one to REBUILD_TOLERANCE: distinct roots,
    however close, change the coefficients by far more than that.
    """
    if len(coefficients) < 2:
        return []
    lead = coefficients[0]
    given = np.array(coefficients, dtype=float)
    roots = [complex(root) for root in np.roots(given)]
    degree = len(roots)

    def rebuilds(candidate: list[complex]) -> bool:
        rebuilt = lead * np.real(np.poly(candidate))
        scale = abs(lead) * np.abs(np.poly([-abs(root) for root in candidate]))
        return bool(np.all(np.abs(rebuilt - given) <= REBUILD_TOLERANCE * scale + 1e-300))

    def clusters(members: list[int], largest: int) -> list[list[int]]:
        """Members linked within the scatter of a root of multiplicity ``largest``."""
        if largest < 2:
            return [[index] for index in members]
        radius = SCATTER_ALLOWANCE * np.finfo(float).eps ** (1.0 / largest)
        groups: list[list[int]] = []
        for index in members:
            near = [group for group in groups
                    if any(abs(roots[index] - roots[other]) <= radius * max(abs(roots[other]), abs(roots[index]))
                           for other in group)]
            merged = [index] + [member for group in near for member in group]
            groups = [group for group in groups if group not in near] + [merged]
        return groups

    current = list(roots)
    found: list[tuple[complex, int]] = []
    pending = [(list(range(degree)), degree)]
    while pending:
        members, largest = pending.pop()
        for group in clusters(members, largest):
            if len(group) == 1:
                found.append((roots[group[0]], 1))
                continue
            mean = sum(roots[index] for index in group) / len(group)
            if abs(mean.imag) <= REAL_TOLERANCE * abs(mean):
                mean = complex(mean.real, 0.0)
            trial = [mean if index in group else root for index, root in enumerate(current)]
            if rebuilds(trial):
                current = trial
                found.append((mean, len(group)))
            else:
                pending.append((group, len(group) - 1))
    found = [(complex(root.real, 0.0) if abs(root.imag) <= REAL_TOLERANCE * abs(root) else root, count)
             for root, count in found]
    # A conjugate pair appears once, with its positive imaginary part.
    distinct = [(root, count) for root, count in found if root.imag >= 0]
    return sorted(distinct, key=lambda item: -abs(item[0]))


def describe_roots(roots: list[tuple[complex, int]]) -> str:
    def one(root: complex, count: int) -> str:
        value = f"{root.real:.4g}" if root.imag == 0 else f"{root.real:.4g} ± {root.imag:.4g}j"
        return value + (f" (×{count})" if count > 1 else "")

    return ", ".join(one(root, count) for root, count in roots)


class _NotReducible(Exception):
    """The half rule does not apply to the plant: the reason, for the model's derivation."""


def _lags_and_delay(plant: Plant) -> tuple[list[float], float, str]:
    """The plant's lag time constants (largest first) and the dead time its right-half-plane zeros add."""
    parameters = plant.parameters
    if plant.kind == "fopdt":
        return [parameters["time_constant"]], 0.0, ""
    if plant.kind == "sopdt":
        return list(parameters["time_constants"]), 0.0, ""
    if plant.kind == "integrating":
        lag = parameters.get("time_constant")
        return ([lag] if lag else []), 0.0, ""
    poles = [(pole, count) for pole, count in grouped_roots(plant.den) if pole != 0]
    complex_poles = [(pole, count) for pole, count in poles if pole.imag]
    if complex_poles:
        raise _NotReducible(f"it has complex poles ({describe_roots(complex_poles)})")
    lags = [-1.0 / pole.real for pole, count in poles for _ in range(count)]
    zeros = grouped_roots(plant.num)
    left = [(zero, count) for zero, count in zeros if zero.imag or zero.real < 0]
    if left:
        raise _NotReducible(f"it has left-half-plane or complex zeros ({describe_roots(left)})")
    inverse_response = sum(count / zero.real for zero, count in zeros)
    repeated = [(pole, count) for pole, count in poles if count > 1]
    note = f", poles {describe_roots(repeated)}" if repeated else ""
    if inverse_response:
        note += f", inverse-response zeros add {inverse_response:.6g} s of dead time"
    return sorted(lags, reverse=True), inverse_response, note


def _check_stable(plant: Plant) -> None:
    unstable = [(pole, count) for pole, count in grouped_roots(plant.den) if pole.real > 0]
    if unstable:
        raise ConfigError("plant.den", f"the plant is unstable (poles at s = {describe_roots(unstable)}); the "
                          "model-based rules need a stable or integrating plant: use --rule zn-table or "
                          "tyreus-luyben")


def reduce(plant: Plant, sample_period: float, keep_second_lag: bool = False) -> Model:
    """The first-order (or, with ``keep_second_lag``, second-order) model of ``plant``.

    Skogestad's half rule where it applies (real poles, right-half-plane zeros), else the FOPDT fitted
    to the plant's own step response (:func:`step_fit`), which every stable or integrating plant has.
    """
    _check_stable(plant)
    try:
        return half_rule(plant, sample_period, keep_second_lag)
    except _NotReducible as reason:
        return step_fit(plant, sample_period, f"the half rule reduces real lags and right-half-plane zeros only, "
                        f"and {reason}")


def half_rule(plant: Plant, sample_period: float, keep_second_lag: bool = False) -> Model:
    """Skogestad (2003), §3.1: the largest neglected lag is split evenly between the smallest kept lag and
    the dead time; smaller lags and inverse-response time constants go to the dead time in full. The
    zero-order hold adds half a sample period of dead time.
    """
    lags, inverse_response, note = _lags_and_delay(plant)
    integrating = plant.integrators == 1
    kept = ([math.inf] if integrating else []) + lags
    count = 2 if keep_second_lag else 1
    dead_time = plant.dead_time + inverse_response + sample_period / 2
    if len(kept) > count:
        neglected = kept[count:]
        kept = kept[:count]
        kept[-1] += neglected[0] / 2
        dead_time += neglected[0] / 2 + sum(neglected[1:])
    time_constant = kept[0]
    second = kept[1] if len(kept) > 1 else 0.0
    rule = f"half rule on {plant.describe()}{note}" if len(lags) + integrating > count or inverse_response \
        else plant.describe()
    return Model(plant.static_gain, time_constant, dead_time, second, f"{rule}; the hold adds T/2", sample_period,
                 "half rule")


@dataclass(frozen=True)
class StepResponse:
    """The plant's response to a unit step of its input, dead time included."""

    time: np.ndarray
    output: np.ndarray


def step_response(plant: Plant, duration: float | None = None, points: int = STEP_POINTS) -> StepResponse:
    """The plant's unit step response (python-control), long enough for its slowest mode to settle."""
    import control

    if duration is None:
        rates = [abs(pole.real) for pole, _ in grouped_roots(plant.den) if pole != 0]
        duration = plant.dead_time + SETTLING_TIME_CONSTANTS / min(rates) if rates else plant.dead_time + 1.0
    time = np.linspace(0.0, duration, points)
    _, output = control.step_response(plant.transfer_function(), time)
    delayed = np.interp(time - plant.dead_time, time, np.asarray(output, dtype=float).reshape(-1), left=0.0)
    return StepResponse(time, delayed)


def step_fit(plant: Plant, sample_period: float, reason: str) -> Model:
    """The FOPDT that AMIGO's authors read off a step response: K from its final value, the apparent dead
    time L where the tangent at its steepest point crosses the initial level, and T from the time T63 at
    which it reaches 63 % of its change, T = T63 − L (Åström & Hägglund 2006, §2.7 and §7.4). For an
    integrating plant, K·e^(−Ls)/s with K the final slope and L where that asymptote crosses zero.
    """
    response = step_response(plant)
    time, output = response.time, response.output
    slope = np.gradient(output, time)
    if plant.integrators:
        gain = float(slope[-1])
        dead_time = float(time[-1] - output[-1] / gain)
        time_constant = math.inf
        how = "its final slope and where that asymptote crosses zero"
    else:
        gain = plant.static_gain
        sign = 1.0 if gain > 0 else -1.0
        steepest = int(np.argmax(sign * slope))
        dead_time = float(time[steepest] - output[steepest] / slope[steepest])
        normalised = output / gain
        index = int(np.argmax(normalised >= 1 - math.exp(-1)))
        fraction = (1 - math.exp(-1) - normalised[index - 1]) / (normalised[index] - normalised[index - 1])
        t63 = float(time[index - 1] + fraction * (time[index] - time[index - 1]))
        dead_time = max(dead_time, 0.0)
        time_constant = max(t63 - dead_time, sample_period)
        how = "the tangent at its steepest point and its 63 % time"
    derivation = (f"FOPDT fitted to the step response of {plant.describe()} ({how}), because {reason}; "
                  "the hold adds T/2")
    return Model(gain, time_constant, dead_time + sample_period / 2, 0.0, derivation, sample_period,
                 "step-response fit")


def controller_error(rule: str, controller: str, supported: tuple[str, ...]) -> UsageError:
    return UsageError(f"--controller {controller}: {rule} gives {' and '.join(supported)} only; "
                      f"use --controller {supported[-1]}")


def zn_table(controller: str, kc: float, pc: float) -> Gains:
    """AVR221 Table 2-1 (Ziegler & Nichols 1942, the ultimate-sensitivity method)."""
    kp_ratio, ti_ratio, td_ratio = ZIEGLER_NICHOLS[controller]
    return Gains(kp_ratio * kc, ti_ratio * pc or None, td_ratio * pc or None,
                 note=f"Kc = {kc:.6g}, Pc = {pc:.6g} s of the sampled loop")


def tyreus_luyben(controller: str, kc: float, pc: float) -> Gains:
    if controller not in TYREUS_LUYBEN:
        raise controller_error("tyreus-luyben", controller, tuple(TYREUS_LUYBEN))
    kp_ratio, ti_ratio, td_ratio = TYREUS_LUYBEN[controller]
    return Gains(kp_ratio * kc, ti_ratio * pc, td_ratio * pc or None,
                 note=f"Kc = {kc:.6g}, Pc = {pc:.6g} s of the sampled loop")


def amigo(controller: str, model: Model) -> Gains:
    """Åström & Hägglund's AMIGO rules for PI and PID, with their setpoint weight."""
    if controller not in ("PI", "PID"):
        raise controller_error("amigo", controller, ("PI", "PID"))
    k, t, dead = model.gain, model.time_constant, model.dead_time
    b = 0.0 if model.normalised_dead_time <= AMIGO_WEIGHT_SWITCH else 1.0
    note = f"model {model.describe()} ({model.derivation}), τ = {model.normalised_dead_time:.4g}"
    if model.plant_dead_time < AMIGO_MIN_DEAD_TIME_SAMPLES * model.sample_period:
        # The loop is still tuned; its Ms, checked on the sampled loop, says how far the rule missed.
        note += (f"; dead time under {AMIGO_MIN_DEAD_TIME_SAMPLES} sample periods: the sampling dominates and "
                 "AMIGO's Ms of 1.4 need not hold")
    if model.integrating:  # the rules' limits as T → ∞ with K/T the integrating gain
        if controller == "PI":
            return Gains(0.35 / (k * dead), 13.35 * dead, b=b, note=note)
        return Gains(0.45 / (k * dead), 8.0 * dead, 0.5 * dead, b=b, note=note)
    if controller == "PI":
        kp = 0.15 / k + (0.35 - dead * t / (dead + t) ** 2) * t / (k * dead)
        ti = 0.35 * dead + 13 * dead * t**2 / (t**2 + 12 * dead * t + 7 * dead**2)
        return Gains(kp, ti, b=b, note=note)
    kp = (0.2 + 0.45 * t / dead) / k
    ti = (0.4 * dead + 0.8 * t) / (dead + 0.1 * t) * dead
    td = 0.5 * dead * t / (0.3 * dead + t)
    return Gains(kp, ti, td, b=b, note=note)


def _from_series(kc: float, ti: float, td: float) -> tuple[float, float, float]:
    """Series (interacting) Kc·(1 + 1/(Ti s))·(1 + Td s) as the standard form pid.c computes."""
    factor = 1 + td / ti
    return kc * factor, ti * factor, td / factor


def simc(controller: str, model: Model, tau_c: float | None) -> Gains:
    """Skogestad's SIMC rules; PID is the series form with Td = T2, converted to the standard form."""
    if controller not in ("PI", "PID"):
        raise controller_error("simc", controller, ("PI", "PID"))
    closed = model.dead_time if tau_c is None else tau_c
    k, t, dead = model.gain, model.time_constant, model.dead_time
    note = f"model {model.describe()} ({model.derivation}), τc = {closed:.6g} s"
    if model.integrating:
        kc, ti = 1.0 / (k * (closed + dead)), 4.0 * (closed + dead)
    else:
        kc, ti = t / (k * (closed + dead)), min(t, 4.0 * (closed + dead))
    if controller == "PI":
        return Gains(kc, ti, note=note)
    if not model.second_lag:
        raise UsageError("--controller PID: simc PID needs a second lag (an sopdt plant, an integrating plant "
                         "with a time_constant, or a transfer function with two or more lags); use --controller PI")
    kp, ti, td = _from_series(kc, ti, model.second_lag)
    return Gains(kp, ti, td, note=note)


def lambda_tuning(controller: str, model: Model, closed_loop_time: float | None) -> Gains:
    """Lambda (IMC) tuning: PI with Ti = T; PID from the first-order Padé approximation of the dead time."""
    if controller not in ("PI", "PID"):
        raise controller_error("lambda", controller, ("PI", "PID"))
    k, t, dead = model.gain, model.time_constant, model.dead_time
    lam = 3.0 * dead if closed_loop_time is None else closed_loop_time
    note = f"model {model.describe()} ({model.derivation}), λ = {lam:.6g} s"
    if model.integrating:
        if controller == "PID":
            raise UsageError("--controller PID: lambda gives PI only for an integrating plant; use --controller PI")
        return Gains((2 * lam + dead) / (k * (lam + dead) ** 2), 2 * lam + dead, note=note)
    if controller == "PI":
        return Gains(t / (k * (lam + dead)), t, note=note)
    return Gains((2 * t + dead) / (k * (2 * lam + dead)), t + dead / 2, t * dead / (2 * t + dead), note=note)
