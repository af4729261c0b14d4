"""Tuning rules against values worked out by hand from the published formulas, to 1e-9.

Every expected number below is derived in its comment from the rule's formula and the plant's
parameters, never taken from the code under test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from avrpid.gen.config import ConfigError
from avrpid.sim import plants
from avrpid.tune import design, loop, rules

TOLERANCE = 1e-9


def _plant(body: str) -> plants.Plant:
    return plants.parse("[plant]\n" + body.replace("'", '"') + "\n")


@dataclass(frozen=True)
class UltimateCase:
    name: str
    plant: str
    sample_period: float
    kc: float
    pc: float


_A = math.exp(-0.01 / 0.5)  # the sampled lag's pole for τ = 0.5 s at T = 0.01 s

ULTIMATE_CASES = [
    # G(z) = K(1 − a)/(z − a): the phase reaches −180° only at Nyquist, z = −1, where |G| = K(1 − a)/(1 + a).
    UltimateCase("first-order lag", "type = 'fopdt'\ngain = 2.0\ntime_constant = 0.5", 0.01,
                 (1 + _A) / (2.0 * (1 - _A)), 2 * 0.01),
    # One sample of dead time, G(z) = K(1 − a)/(z(z − a)): arg(e^{jθ} − a) = π − θ gives cos θ = a/2,
    # and there |e^{jθ} − a|² = 1 − 2a·cos θ + a² = 1, so Kc = 1/(K(1 − a)), Pc = 2πT/arccos(a/2).
    UltimateCase("first-order lag, one sample of dead time",
                 "type = 'fopdt'\ngain = 2.0\ntime_constant = 0.5\ndead_time = 0.01", 0.01,
                 1 / (2.0 * (1 - _A)), 2 * math.pi * 0.01 / math.acos(_A / 2)),
    # G(z) = KT/(z − 1): −180° at Nyquist, |G| = KT/2, so Kc = 2/(KT) = 2/(3·0.02), Pc = 2T.
    UltimateCase("integrator", "type = 'integrating'\ngain = 3.0", 0.02, 2 / (3.0 * 0.02), 2 * 0.02),
    # G(z) = KT/(z(z − 1)): arg = −θ − (π/2 + θ/2) = −π at θ = π/3, where |e^{jθ} − 1| = 2 sin(π/6) = 1:
    # Kc = 1/(KT), Pc = 2πT/(π/3) = 6T.
    UltimateCase("integrator, one sample of dead time", "type = 'integrating'\ngain = 3.0\ndead_time = 0.02", 0.02,
                 1 / (3.0 * 0.02), 6 * 0.02),
]

#: AVR221 Table 2-1: (Kp/Kc, Ti/Pc, Td/Pc), typed in from the application note.
AVR221_TABLE = {"P": (0.5, None, None), "PI": (0.45, 0.85, None), "PD": (0.65, None, 0.12),
                "PID": (0.65, 0.5, 0.12)}
#: Tyreus & Luyben (1992): PI Kc/3.2, 2.2·Pc; PID Kc/2.2, 2.2·Pc, Pc/6.3.
TYREUS_LUYBEN_TABLE = {"PI": (1 / 3.2, 2.2, None), "PID": (1 / 2.2, 2.2, 1 / 6.3)}


@pytest.mark.parametrize("case", ULTIMATE_CASES, ids=lambda case: case.name)
def test_ultimate_point_of_the_sampled_loop(case: UltimateCase) -> None:
    point = loop.ultimate_point(_plant(case.plant).sampled(case.sample_period))
    assert point.gain == pytest.approx(case.kc, rel=TOLERANCE)
    assert point.period == pytest.approx(case.pc, rel=TOLERANCE)


def _expected(table: dict, controller: str, case: UltimateCase) -> tuple[float, float | None, float | None]:
    kp, ti, td = table[controller]
    return kp * case.kc, ti * case.pc if ti else None, td * case.pc if td else None


def _assert_gains(gains: rules.Gains, kp: float, ti: float | None, td: float | None) -> None:
    assert gains.kp == pytest.approx(kp, rel=TOLERANCE)
    for value, expected in ((gains.ti, ti), (gains.td, td)):
        assert (value is None) == (expected is None)
        if expected is not None:
            assert value == pytest.approx(expected, rel=TOLERANCE)


@pytest.mark.parametrize("controller", AVR221_TABLE)
@pytest.mark.parametrize("case", ULTIMATE_CASES, ids=lambda case: case.name)
def test_zn_table_is_avr221_table_2_1_on_the_sampled_ultimate_point(case: UltimateCase, controller: str) -> None:
    request = design.Request("zn-table", controller, case.sample_period)
    _assert_gains(design.gains_for(_plant(case.plant), request), *_expected(AVR221_TABLE, controller, case))


@pytest.mark.parametrize("controller", TYREUS_LUYBEN_TABLE)
@pytest.mark.parametrize("case", ULTIMATE_CASES, ids=lambda case: case.name)
def test_tyreus_luyben_on_the_sampled_ultimate_point(case: UltimateCase, controller: str) -> None:
    request = design.Request("tyreus-luyben", controller, case.sample_period)
    _assert_gains(design.gains_for(_plant(case.plant), request), *_expected(TYREUS_LUYBEN_TABLE, controller, case))


@dataclass(frozen=True)
class RuleCase:
    name: str
    plant: str
    request: design.Request
    kp: float
    ti: float | None
    td: float | None
    b: float | None = None


# The plants have dead time 0.24 s at T = 0.02 s, so every model's L is 0.24 + T/2 = 0.25 s.
FOPDT = "type = 'fopdt'\ngain = 1.0\ntime_constant = 1.0\ndead_time = 0.24"
INTEGRATING = "type = 'integrating'\ngain = 0.5\ndead_time = 0.24"
SOPDT = "type = 'sopdt'\ngain = 2.0\ntime_constants = [1.0, 0.2]\ndead_time = 0.24"
RULE_CASES = [
    # AMIGO PID, K = 1, T = 1, L = 0.25: Kp = (0.2 + 0.45·T/L)/K = 0.2 + 1.8 = 2;
    # Ti = (0.4L + 0.8T)/(L + 0.1T)·L = 0.9/0.35·0.25 = 9/14; Td = 0.5LT/(0.3L + T) = 0.125/1.075 = 5/43;
    # τ = L/(L + T) = 0.2 <= 0.5, so b = 0.
    RuleCase("amigo PID", FOPDT, design.Request("amigo", "PID", 0.02), 2.0, 9 / 14, 5 / 43, 0.0),
    # AMIGO PI: Kp = 0.15/K + (0.35 − LT/(L + T)²)·T/(KL) = 0.15 + (0.35 − 0.16)·4 = 0.91;
    # Ti = 0.35L + 13LT²/(T² + 12LT + 7L²) = 0.0875 + 3.25/4.4375 = 0.0875 + 52/71.
    RuleCase("amigo PI", FOPDT, design.Request("amigo", "PI", 0.02), 0.91, 0.0875 + 52 / 71, None, 0.0),
    # AMIGO, integrating (the limits T → ∞ with K/T = Kv = 0.5): PID Kp = 0.45/(Kv·L) = 3.6, Ti = 8L = 2,
    # Td = 0.5L = 0.125; PI Kp = 0.35/(Kv·L) = 2.8, Ti = 13.35L = 3.3375.
    RuleCase("amigo PID integrating", INTEGRATING, design.Request("amigo", "PID", 0.02), 3.6, 2.0, 0.125, 0.0),
    RuleCase("amigo PI integrating", INTEGRATING, design.Request("amigo", "PI", 0.02), 2.8, 3.3375, None, 0.0),
    # SIMC PI, τc = L = 0.25: Kc = T/(K(τc + L)) = 1/0.5 = 2, τI = min(T, 4(τc + L)) = min(1, 2) = 1.
    RuleCase("simc PI", FOPDT, design.Request("simc", "PI", 0.02), 2.0, 1.0, None),
    # SIMC PI, τc = 0.75: Kc = 1/(0.75 + 0.25) = 1, τI = min(1, 4) = 1.
    RuleCase("simc PI, tau_c", FOPDT, design.Request("simc", "PI", 0.02, tau_c=0.75), 1.0, 1.0, None),
    # SIMC integrating PI, τc = L: Kc = 1/(Kv(τc + L)) = 1/(0.5·0.5) = 4, τI = 4(τc + L) = 2.
    RuleCase("simc PI integrating", INTEGRATING, design.Request("simc", "PI", 0.02), 4.0, 2.0, None),
    # SIMC PID on K = 2, T1 = 1, T2 = 0.2, L = 0.25, τc = L: series Kc = T1/(K(τc + L)) = 1, τI = min(1, 2) = 1,
    # τD = T2 = 0.2; standard form Kp = Kc(1 + τD/τI) = 1.2, Ti = τI + τD = 1.2, Td = τI·τD/(τI + τD) = 1/6.
    RuleCase("simc PID sopdt", SOPDT, design.Request("simc", "PID", 0.02), 1.2, 1.2, 1 / 6),
    # SIMC PI on the same SOPDT by the half rule: T = 1 + 0.2/2 = 1.1, L = 0.25 + 0.1 = 0.35, τc = L:
    # Kc = 1.1/(2·0.7) = 11/14, τI = min(1.1, 2.8) = 1.1.
    RuleCase("simc PI sopdt, half rule", SOPDT, design.Request("simc", "PI", 0.02), 11 / 14, 1.1, None),
    # Lambda PI, λ = 0.75: Kp = T/(K(λ + L)) = 1, Ti = T = 1.
    RuleCase("lambda PI", FOPDT, design.Request("lambda", "PI", 0.02, closed_loop_time=0.75), 1.0, 1.0, None),
    # Lambda (IMC) PID, λ = 0.75: Kp = (2T + L)/(K(2λ + L)) = 2.25/1.75 = 9/7, Ti = T + L/2 = 1.125,
    # Td = TL/(2T + L) = 0.25/2.25 = 1/9.
    RuleCase("lambda PID", FOPDT, design.Request("lambda", "PID", 0.02, closed_loop_time=0.75), 9 / 7, 1.125, 1 / 9),
    # Lambda integrating PI, λ = 0.75: Kp = (2λ + L)/(Kv(λ + L)²) = 1.75/0.5 = 3.5, Ti = 2λ + L = 1.75.
    RuleCase("lambda PI integrating", INTEGRATING, design.Request("lambda", "PI", 0.02, closed_loop_time=0.75),
             3.5, 1.75, None),
    # Lambda's default λ = 3L = 0.75: the same as lambda PI above.
    RuleCase("lambda PI default", FOPDT, design.Request("lambda", "PI", 0.02), 1.0, 1.0, None),
]


@pytest.mark.parametrize("case", RULE_CASES, ids=lambda case: case.name)
def test_model_based_rules(case: RuleCase) -> None:
    gains = design.gains_for(_plant(case.plant), case.request)
    _assert_gains(gains, case.kp, case.ti, case.td)
    assert gains.b == case.b


@dataclass(frozen=True)
class ReductionCase:
    name: str
    plant: str
    keep_second_lag: bool
    gain: float
    time_constant: float
    dead_time: float
    second_lag: float = 0.0


# T = 0.02 s throughout: the hold adds 0.01 s to every dead time.
REDUCTION_CASES = [
    ReductionCase("fopdt", FOPDT, False, 1.0, 1.0, 0.25),
    # Half rule, first order: T = T1 + T2/2 = 1.1, L = 0.24 + T2/2 + 0.01 = 0.35.
    ReductionCase("sopdt to first order", SOPDT, False, 2.0, 1.1, 0.35),
    ReductionCase("sopdt kept", SOPDT, True, 2.0, 1.0, 0.25, 0.2),
    # 2/((s + 1)(0.5s + 1)(0.2s + 1)) = 2/(0.1s³ + 0.8s² + 1.7s + 1): T = 1 + 0.5/2 = 1.25,
    # L = 0.5/2 + 0.2 + 0.01 = 0.46; kept second order: T2 = 0.5 + 0.2/2 = 0.6, L = 0.1 + 0.01 = 0.11.
    ReductionCase("third order", "type = 'transfer_function'\nnum = [2.0]\nden = [0.1, 0.8, 1.7, 1.0]", False,
                  2.0, 1.25, 0.46),
    ReductionCase("third order kept", "type = 'transfer_function'\nnum = [2.0]\nden = [0.1, 0.8, 1.7, 1.0]", True,
                  2.0, 1.0, 0.11, 0.6),
    # (1 − 0.5s)/((s + 1)(0.5s + 1)): the inverse-response time constant 0.5 s is dead time; T = 1 + 0.25,
    # L = 0.5 + 0.25 + 0.01 = 0.76.
    ReductionCase("inverse response", "type = 'transfer_function'\nnum = [-0.5, 1.0]\nden = [0.5, 1.5, 1.0]", False,
                  1.0, 1.25, 0.76),
    # 0.5/(s(2s + 1)): the integrator keeps the place of the largest lag; L = 2/2 + 0.3 + 0.01 = 1.31.
    ReductionCase("integrating with lag", "type = 'integrating'\ngain = 0.5\ntime_constant = 2.0\ndead_time = 0.3",
                  False, 0.5, math.inf, 1.31),
    ReductionCase("integrating with lag kept", "type = 'integrating'\ngain = 0.5\ntime_constant = 2.0\n"
                  "dead_time = 0.3", True, 0.5, math.inf, 0.31, 2.0),
]


@pytest.mark.parametrize("case", REDUCTION_CASES, ids=lambda case: case.name)
def test_half_rule_reduction(case: ReductionCase) -> None:
    model = rules.reduce(_plant(case.plant), 0.02, case.keep_second_lag)
    assert model.gain == pytest.approx(case.gain, rel=TOLERANCE)
    assert model.time_constant == pytest.approx(case.time_constant, rel=TOLERANCE)
    assert model.dead_time == pytest.approx(case.dead_time, rel=TOLERANCE)
    assert model.second_lag == pytest.approx(case.second_lag, rel=TOLERANCE, abs=1e-12)


REFUSALS = [
    # (plant, request, ConfigError field or UsageError argument, message fragment)
    ("type = 'transfer_function'\nnum = [1.0]\nden = [1.0, -0.5]", design.Request("amigo", "PI", 0.01),
     "plant.den", "unstable"),
    ("type = 'transfer_function'\nnum = [1.0]\nden = [1.0, 1.0, -2.0]", design.Request("migo", "PI", 0.01),
     "plant.den", "unstable"),
    ("type = 'transfer_function'\nnum = [16.0]\nden = [1.0, 4.0, 16.0]", design.Request("simc", "PID", 0.01),
     "--controller PID", "second lag"),
    (FOPDT, design.Request("amigo", "PI", 0.02, ms=1.4), "--ms", "only the migo rule"),
    (FOPDT, design.Request("migo", "PI", 0.02, ms=3.0), "--ms", "between 1.1 and 2"),
    (FOPDT, design.Request("migo", "PD", 0.02), "--controller PD", "PI and PID only"),
    (FOPDT, design.Request("simc", "PID", 0.02), "--controller PID", "second lag"),
    (FOPDT, design.Request("tyreus-luyben", "P", 0.02), "--controller P", "PI and PID only"),
    (FOPDT, design.Request("amigo", "PD", 0.02), "--controller PD", "PI and PID only"),
    (INTEGRATING, design.Request("lambda", "PID", 0.02), "--controller PID", "PI only"),
    (FOPDT, design.Request("amigo", "PI", 0.02, tau_c=1.0), "--tau-c", "only the simc rule"),
    (FOPDT, design.Request("simc", "PI", 0.02, tau_c=-1.0), "--tau-c", "must be > 0"),
    (FOPDT, design.Request("simc", "PI", 0.02, closed_loop_time=1.0), "--lambda", "only the lambda rule"),
]


@pytest.mark.parametrize(("plant", "request_", "where", "message"), REFUSALS,
                         ids=[f"{case[1].rule}-{case[2]}" for case in REFUSALS])
def test_rules_refuse_what_they_do_not_cover(plant: str, request_: design.Request, where: str, message: str) -> None:
    with pytest.raises((ConfigError, rules.UsageError)) as raised:
        design.gains_for(_plant(plant), request_)
    if isinstance(raised.value, ConfigError):
        assert raised.value.field == where
    else:
        assert str(raised.value).startswith(where + ":")
    assert message in str(raised.value)


# Five equal lags (3s + 1)^5 = 243s⁵ + 405s⁴ + 270s³ + 90s² + 15s + 1, and eight (s + 1)^8, expanded: numpy's
# roots scatter by about eps^(1/m), up to 2 % for m = 8, some of them complex.
FIVE_LAGS = (243.0, 405.0, 270.0, 90.0, 15.0, 1.0)
EIGHT_LAGS = (1.0, 8.0, 28.0, 56.0, 70.0, 56.0, 28.0, 8.0, 1.0)


@pytest.mark.parametrize(("den", "expected"), [
    (FIVE_LAGS, [(-1 / 3, 5)]),
    (EIGHT_LAGS, [(-1.0, 8)]),
    # (s + 1)²(s + 2) = s³ + 4s² + 5s + 2: a double root beside a single one.
    ((1.0, 4.0, 5.0, 2.0), [(-2.0, 1), (-1.0, 2)]),
    # (s + 1)(s + 1.01)(s + 2): close but distinct roots stay apart.
    ((1.0, 4.01, 5.03, 2.02), [(-2.0, 1), (-1.01, 1), (-1.0, 1)]),
    # s² + 0.4s + 1: a complex pair, once, with its positive imaginary part.
    ((1.0, 0.4, 1.0), [(complex(-0.2, math.sqrt(0.96)), 1)]),
], ids=["five lags", "eight lags", "double and single", "close but distinct", "complex pair"])
def test_roots_equal_within_the_root_finders_error_are_one_root(den: tuple[float, ...],
                                                                 expected: list[tuple[complex, int]]) -> None:
    found = rules.grouped_roots(den)
    assert [count for _, count in found] == [count for _, count in expected]
    for (root, _), (value, _) in zip(found, expected):
        assert root == pytest.approx(value, rel=1e-9, abs=1e-12)


def test_five_equal_lags_reduce_by_the_half_rule() -> None:
    # 2.5/(3s + 1)^5 at T = 0.03: five lags of 3 s; T = 3 + 3/2 = 4.5, L = 3/2 + 3·3 + 0.03/2 = 10.515.
    plant = _plant(f"type = 'transfer_function'\nnum = [2.5]\nden = {list(FIVE_LAGS)}")
    model = rules.reduce(plant, 0.03)
    assert (model.gain, model.method) == (2.5, "half rule")
    assert model.time_constant == pytest.approx(4.5, rel=TOLERANCE)
    assert model.dead_time == pytest.approx(10.515, rel=TOLERANCE)
    assert "-0.3333 (×5)" in model.derivation


def _underdamped(zeta: float) -> tuple[float, float]:
    """L and T of the tangent-and-63 % fit to 1/(s² + 2ζs + 1), from its closed-form step response
    y = 1 − e^(−ζt)(cos ωd·t + ζ/ωd·sin ωd·t), y' = e^(−ζt)·sin(ωd·t)/ωd, ωd = √(1 − ζ²): the steepest
    point is where tan(ωd·t) = ωd/ζ, and T63 the first root of y = 1 − 1/e."""
    from scipy import optimize

    damped = math.sqrt(1 - zeta**2)

    def y(t: float) -> float:
        return 1 - math.exp(-zeta * t) * (math.cos(damped * t) + zeta / damped * math.sin(damped * t))

    steepest = math.atan2(damped, zeta) / damped
    slope = math.exp(-zeta * steepest) * math.sin(damped * steepest) / damped
    dead_time = steepest - y(steepest) / slope
    t63 = optimize.brentq(lambda t: y(t) - (1 - math.exp(-1)), 0.0, math.pi / damped)
    return dead_time, t63 - dead_time


@pytest.mark.parametrize("zeta", [0.2, 0.5])
def test_an_underdamped_plant_gets_the_fopdt_of_its_step_response(zeta: float) -> None:
    plant = _plant(f"type = 'transfer_function'\nnum = [1.0]\nden = [1.0, {2 * zeta}, 1.0]")
    model = rules.reduce(plant, 0.01)
    dead_time, time_constant = _underdamped(zeta)
    assert model.method == "step-response fit" and "complex poles" in model.derivation
    assert model.gain == pytest.approx(1.0, rel=TOLERANCE)
    assert model.dead_time == pytest.approx(dead_time + 0.005, rel=1e-3)
    assert model.time_constant == pytest.approx(time_constant, rel=1e-3)


def test_a_left_half_plane_zero_gets_the_fopdt_of_its_step_response() -> None:
    # (s + 1)/((2s + 1)(0.5s + 1)(0.1s + 1)): the step response of a first-order-like plant; the fit recovers
    # its gain exactly and lands between its lags.
    plant = _plant("type = 'transfer_function'\nnum = [1.0, 1.0]\nden = [0.1, 1.25, 2.6, 1.0]")
    gains = design.gains_for(plant, design.Request("lambda", "PI", 0.01))
    model = rules.reduce(plant, 0.01)
    assert model.method == "step-response fit" and "left-half-plane" in model.derivation
    assert model.gain == pytest.approx(1.0, rel=TOLERANCE) and 0.1 < model.time_constant < 2.0
    assert "FOPDT fitted to the step response" in gains.note
