"""Exact enough at any sample time: the generator's factors over the whole domain, and closed loops at
T/τ from 10^-4 to 10^-1 within 1 % of the floating-point PID, with the committed docs regenerated."""

from __future__ import annotations

import itertools

import pytest

from avrpid.gen import config, factors
from avrpid.report import accuracy
from avrpid.targets.paths import REPO

# The domain: Kp 0.001..1000, Ki·T 1e-6..1e3 and Kd/T up to 1e4 per count per sample, any int16 output
# range. With T = 1 s, ki and kd are Ki·T and Kd/T themselves. Both ends of each range and values between.
KP = (0.001, 0.0137, 1.0, 57.3, 1000.0)
KI_T = (1e-6, 3.3e-4, 0.25, 1000.0)
KD_T = (0.0, 0.02, 31.0, 10000.0)
OUTPUTS = ((0, 1023), (-32767, 32767), (-100, 100), (0, 255))


@pytest.mark.parametrize(("low", "high"), OUTPUTS)
def test_every_factor_in_the_domain_is_exact_or_keeps_twelve_bits(low: int, high: int) -> None:
    coarse = []
    for kp, ki_t, kd_t in itertools.product(KP, KI_T, KD_T):
        text = (f"[pid]\nsample_period = 1.0\nkp = {kp!r}\nki = {ki_t!r}\nkd = {kd_t!r}\n"
                f"[output]\nmin = {low}\nmax = {high}\n")
        derived = factors.derive(config.parse(text, "domain"))  # refuses a factor more than 1 % off
        coarse += [(kp, ki_t, kd_t, factor) for factor in derived.factors
                   if factor.physical and factor.value != factor.exact and factor.value < 1 << 11]
    assert coarse == []


@pytest.mark.parametrize(("case", "period", "output"), accuracy.cases(),
                         ids=lambda item: getattr(item, "name", None) or
                         (f"{item[0]}..{item[1]}" if isinstance(item, tuple) else f"T{item:g}"))
def test_the_fixed_point_loop_follows_the_floating_point_pid(case: accuracy.PlantCase, period: float,
                                                            output: tuple[int, int, int]) -> None:
    result = accuracy.run(case, period, output)
    assert abs(result.deviation) <= accuracy.TOLERANCE, result
    assert result.worst_bits >= 12


@pytest.mark.parametrize(("case", "period", "output", "change"), accuracy.retune_cases(),
                         ids=lambda item: getattr(item, "name", None) or
                         (f"{item[0]}..{item[1]}" if isinstance(item, tuple) else
                          item.replace(" ", "") if isinstance(item, str) else f"T{item:g}"))
def test_after_a_change_of_gains_the_loop_follows_the_new_gains(case: accuracy.PlantCase, period: float,
                                                               output: tuple[int, int, int], change: str) -> None:
    result = accuracy.retune(case, period, output, change)
    if result is None:
        # Only the tenfold Kp of a loop whose Kd/T is already near the int16 range is unrepresentable.
        assert change == "Kp x0.1" and period == accuracy.PERIODS[0]
        pytest.skip("no int16 factor holds the old gains")
    assert abs(result.deviation) <= accuracy.TOLERANCE, result


def test_avr221_style_byte_scaling_fails_where_the_integral_is_slow() -> None:
    """The comparison the docs make is real: with avrpid 0.1's scaling some of these loops miss the bound
    and some gains are refused."""
    missed = refused = 0
    for item in accuracy.cases():
        try:
            missed += abs(accuracy.run(*item, before=True).deviation) > accuracy.TOLERANCE
        except config.ConfigError:
            refused += 1
    assert missed >= 3 and refused >= 1


def test_the_accuracy_page_and_readme_line_are_what_is_measured_now() -> None:
    advice = "the closed loops changed: run `invoke docs` and commit docs/accuracy.md and README.md"
    assert (REPO / "docs" / "accuracy.md").read_text(encoding="utf-8") == accuracy.page(), advice
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert accuracy.readme_with_summary(readme) == readme, advice
