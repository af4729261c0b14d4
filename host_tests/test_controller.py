"""pid.c on the host (plain and UBSan) against avrpid.model in every layout, AVR221's defects, each fixed,
and the behaviour of the features: manual mode, bumpless gain changes, reverse action, setpoint weights."""

from __future__ import annotations

import dataclasses
import random
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from avrpid import model
from avrpid.gen import config, factors
from avrpid.model import INTEGRAL_LIMIT, Layout, PidParams, Scaling
from avrpid.sim import vectors
from avrpid.targets import host
from avrpid.targets.paths import INCLUDE, LIBRARY_SOURCES, library_files
from modes import run_script
from support import PROFILE, HostBuild, build_for, random_steps

INT16 = st.integers(-32768, 32767)
FACTOR = st.one_of(st.sampled_from([0, 1, 127, 128, 32767]), st.integers(0, 32767))
# Beyond the accepted ranges too: pid_init must normalise these, identically to the model.
ANY_FACTOR = st.one_of(FACTOR, st.integers(-32768, -1))
ANY_I_LIMIT = st.one_of(st.sampled_from([0, 1, -1, 128 * 32767, INTEGRAL_LIMIT, -INTEGRAL_LIMIT]),
                        st.integers(-(2**31), 2**31 - 1))
FRACTION = st.one_of(st.sampled_from([0, 1, 65535]), st.integers(0, 65535))
# Any four shift bytes, or none (the layout's): a fixed layout must ignore them, another normalise them.
ANY_SCALING = st.one_of(st.none(), st.builds(Scaling, *[st.integers(0, 255)] * 4))

STEPS_PER_EXAMPLE = 256
BULK_EXAMPLES = {"full": 400, "quick": 40}[PROFILE]
SHRINKING_EXAMPLES = {"full": 300, "quick": 50}[PROFILE]


@st.composite
def params(draw: st.DrawFn, factor: st.SearchStrategy[int] = ANY_FACTOR) -> PidParams:
    low, high = sorted((draw(INT16), draw(INT16)))
    if draw(st.booleans()):
        low, high = high, low  # max below min must be normalised as well
    return PidParams(draw(factor), draw(factor), draw(factor), low, high, draw(ANY_I_LIMIT), draw(ANY_I_LIMIT),
                     draw(factor), draw(factor), draw(FRACTION), draw(FRACTION), draw(ANY_SCALING))


def host_outputs(build: HostBuild, parameters: PidParams, samples: list[tuple[int, int]]) -> list[int]:
    controller = host.HostPid(build.module, parameters)
    return controller.steps([s for s, _ in samples], [m for _, m in samples])


@settings(max_examples=BULK_EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(parameters=params(), seed=st.integers(0, 2**32 - 1))
def test_bulk_random_steps_equal_the_model(host_build: HostBuild, parameters: PidParams, seed: int) -> None:
    samples = vectors.random_samples(seed, STEPS_PER_EXAMPLE)
    assert host_outputs(host_build, parameters, samples) == model.run(host_build.layout, parameters, samples)
    random_steps[host_build.name] += len(samples)


@settings(max_examples=SHRINKING_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(parameters=params(), samples=st.lists(st.tuples(INT16, INT16), min_size=1, max_size=40))
def test_any_sequence_equals_the_model(host_build: HostBuild, parameters: PidParams,
                                       samples: list[tuple[int, int]]) -> None:
    assert host_outputs(host_build, parameters, samples) == model.run(host_build.layout, parameters, samples)


@pytest.mark.parametrize("gain_set", vectors.GAIN_SETS, ids=lambda gain_set: gain_set.name)
def test_corners_equal_the_model(host_build: HostBuild, gain_set: vectors.GainSet) -> None:
    samples = vectors.corner_samples()
    assert host_outputs(host_build, gain_set.params, samples) == model.run(host_build.layout, gain_set.params,
                                                                           samples)


LAYOUT_PARAMETER_SETS = {"full": 60, "quick": 10}[PROFILE]


def test_every_layout_equals_the_model_through_mode_and_gain_changes(layout_build: HostBuild) -> None:
    """Each extra layout (weights, filter, back-calculation, reverse, each scaling) on random inputs."""
    generator = random.Random(f"layout-{layout_build.name}")
    failures = []
    for gain_set in vectors.GAIN_SETS:
        controller = host.HostPid(layout_build.module, gain_set.params)
        failures.append(run_script(controller, layout_build.layout, gain_set.params, vectors.corner_samples(),
                                   generator))
    for _ in range(LAYOUT_PARAMETER_SETS):
        parameters = vectors.random_params(generator)
        samples = vectors.random_samples(generator.getrandbits(32), STEPS_PER_EXAMPLE)
        failures.append(run_script(host.HostPid(layout_build.module, parameters), layout_build.layout,
                                   parameters, samples, generator))
        random_steps[layout_build.name] += len(samples)
    assert [failure for failure in failures if failure] == []


OUT_OF_RANGE_EXAMPLES = {"full": 60, "quick": 10}[PROFILE]


@settings(max_examples=OUT_OF_RANGE_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(first=params(), second=params(), seed=st.integers(0, 2**32 - 1))
def test_every_layout_normalises_out_of_range_parameters_as_the_model(layout_build: HostBuild, first: PidParams,
                                                                      second: PidParams, seed: int) -> None:
    """Negative factors of every kind (the setpoint weights' included), integral limits beyond 2^29 and in
    the wrong order, output limits crossed: pid_init and pid_set_params normalise them as the model does, in
    every layout, so that the layouts with weight factors check their clamps too."""
    samples = vectors.random_samples(seed, 64)
    controller, reference = host.HostPid(layout_build.module, first), model.Pid(layout_build.layout, first)
    outputs = [(controller.step(*sample), reference.step(*sample)) for sample in samples[:32]]
    controller.set_params(second)
    reference.set_params(second)
    outputs += [(controller.step(*sample), reference.step(*sample)) for sample in samples[32:]]
    assert [host_output for host_output, _ in outputs] == [model_output for _, model_output in outputs]
    assert controller.integral == reference.integral


def test_the_host_build_is_rebuilt_when_any_file_pid_c_includes_changes() -> None:
    """The host builds are cached by the content of what they depend on: every file that pid.c includes,
    directly or through another, must be among those."""
    included, pending = set(), [LIBRARY_SOURCES[0]]
    while pending:
        for name in re.findall(r'^#include "([^"]+)"', pending.pop().read_text(), re.MULTILINE):
            path = next((folder / name for folder in (INCLUDE, LIBRARY_SOURCES[0].parent) if (folder / name).exists()),
                        None)
            if path is not None and path not in included:
                included.add(path)
                pending.append(path)
    assert len(included) >= 8 and included <= set(library_files())


def test_long_saturation_holds_the_integral_at_its_limit(host_build: HostBuild) -> None:
    parameters = PidParams(32767, 32767, 32767, -32768, 32767, -INTEGRAL_LIMIT, INTEGRAL_LIMIT)
    controller = host.HostPid(host_build.module, parameters)
    assert set(controller.steps([32767] * 5000, [-32768] * 5000)) == {32767}
    assert controller.integral == INTEGRAL_LIMIT
    assert set(controller.steps([-32768] * 5000, [32767] * 5000)) == {-32768}
    assert controller.integral == -INTEGRAL_LIMIT


def test_reset_integrator_keeps_the_derivative_history(avr221_build: HostBuild) -> None:
    parameters = PidParams(0, 100, 128, -32767, 32767, -128 * 32767, 128 * 32767)
    controller = host.HostPid(avr221_build.module, parameters)
    reference = model.Pid(avr221_build.layout, parameters)
    for setpoint, measurement in [(1000, 0), (1000, 10), (1000, 30)]:
        assert controller.step(setpoint, measurement) == reference.step(setpoint, measurement)
    controller.reset_integrator()
    reference.reset_integrator()
    assert controller.integral == 0
    # The integral restarts from 100·960 = 96000; D adds 128·(30 − 40) = −1280, so the derivative
    # still sees y(n−1) = 30: (96000 − 1280 + 64) >> 7 = floor(740.5) = 740.
    assert controller.step(1000, 40) == reference.step(1000, 40) == 740


FULL = (-32767, 32767, -128 * 32767, 128 * 32767)


# Each AVR221 defect, with the value worked out by hand from the spec
# u = clamp(floor((P·e + integral + D·Δy + 64) / 128)), in a layout with AVR221's own scaling.
@pytest.mark.parametrize(("defect", "parameters", "samples", "expected"), [
    # 1: e = 30000 − (−30000) = 60000, not int16's wrapped −5536. P = 1: (60000 + 64) >> 7 = 469.
    ("error does not wrap", (1, 0, 0, *FULL), [(30000, -30000)], [469]),
    # 2: D = 64, y 0 -> 1300: 64·(−1300) = −83200 -> −650, not 16-bit int's wrapped 17664 / 128.
    ("D product does not wrap", (0, 0, 64, *FULL), [(0, 0), (0, 1300)], [0, -650]),
    # 3: P = 1 with e = 16383 and 16384 gives 128 and 128, not AVR221's jump from 127 to 255.
    ("P clamp is continuous", (1, 0, 0, *FULL), [(16383, 0), (16384, 0)], [128, 128]),
    # 4: I = 0 must not integrate: the output stays P·e with P = 0, that is 0, for ever.
    ("I factor 0 never integrates", (0, 0, 0, *FULL), [(32767, -32768)] * 3000, [0] * 3000),
    # 7: D = 128 and a first measurement of 100: no kick, the output is 0 (AVR221: −100).
    ("no derivative kick on the first sample", (0, 0, 128, *FULL), [(100, 100), (100, 100)], [0, 0]),
    # 8: P = 1: e = 64 is 0.5 -> 1, e = 63 -> 0, e = −64 is −0.5 -> 0, e = −65 -> −1.
    ("rounds to nearest", (1, 0, 0, *FULL), [(64, 0), (63, 0), (-64, 0), (-65, 0)], [1, 0, 0, -1]),
    # 6: negative factors are treated as 0 rather than dividing by zero or flipping the clamps.
    ("negative factors are zero", (-1, -1, -1, *FULL), [(1000, 0), (1000, 500)], [0, 0]),
    # 6: factor 32767 (AVR221 overflowed Factor + 1): 32767·1000 + 32767·1000 (integral) = 65534000 -> clamp.
    ("maximum factor", (32767, 32767, 0, *FULL), [(1000, 0)], [32767]),
])
def test_avr221_defect_is_fixed(avr221_build: HostBuild, defect: str, parameters: tuple[int, ...],
                                samples: list[tuple[int, int]], expected: list[int]) -> None:
    params_ = PidParams(*parameters)
    assert host_outputs(avr221_build, params_, samples) == expected
    assert model.run(avr221_build.layout, params_, samples) == expected


def test_windup_is_bounded_by_the_output_range(avr221_build: HostBuild) -> None:
    # Defect 5: with I = 128 AVR221's sum could reach 254x the output range. Here the integral is
    # capped at the output range (128·32767 in 1/128 counts), however long the error lasts.
    controller = host.HostPid(avr221_build.module, PidParams(0, 128, 0, *FULL))
    controller.steps([32767] * 2000, [0] * 2000)
    assert controller.integral == 128 * 32767
    # The error reverses: after exactly one step the output has left the positive limit.
    assert controller.step(0, 32767) < 32767


def _in_a_fresh_process(config_header: Path, variant: str, calls: str) -> subprocess.CompletedProcess[str]:
    """Run ``calls`` on ``lib``, the host build of ``config_header`` in ``variant``, in a child process: undefined
    behaviour aborts a sanitized build, and should fail a test, not end the test run."""
    program = textwrap.dedent(f"""
        from pathlib import Path
        from avrpid.targets import host
        module = host.build(Path({str(config_header)!r}), {variant!r})
        ffi, lib = module.ffi, module.lib
    """) + textwrap.dedent(calls)
    return subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, check=False)


@pytest.mark.parametrize("variant", host.SANITIZED)
def test_the_sanitized_variants_really_trap_signed_overflow(example_header: Path, variant: str) -> None:
    """A sanitized variant proves something only if undefined behaviour aborts it: an addition compiled into
    the variant's own module, with its own flags, overflows."""
    result = _in_a_fresh_process(example_header, variant, """
        print(lib.avrpid_host_probe_add(1, 2))
        lib.avrpid_host_probe_add(2**31 - 1, 1)
        print("not trapped")
    """)
    assert result.stdout.splitlines()[:1] == ["3"]
    assert result.returncode != 0 and "not trapped" not in result.stdout
    assert "signed integer overflow" in result.stderr


# Kp 2, Ti 0.32 s, Td 0.02 s, N = 10 at T = 10 ms: the filter factor is 54613, above 32768, where the low
# half of distance × filter_factor overflowed a 32-bit int when formed from two promoted uint16_t.
LARGE_FILTER_FACTOR = ("[pid]\nsample_period = 0.01\nkp = 2.0\nti = 0.32\ntd = 0.02\nn = 10\n"
                       "[output]\nmin = 0\nmax = 1023\n")


@pytest.mark.parametrize("variant", host.SANITIZED)
def test_a_filter_factor_above_32768_is_defined_behaviour(variant: str) -> None:
    build = build_for("large_filter_factor", LARGE_FILTER_FACTOR)
    params_ = factors.derive_all(config.parse_controllers(LARGE_FILTER_FACTOR, "large_filter_factor"))[0].params
    assert params_.filter_factor == 54613  # 65536·T/(T + Td/N) = 65536·10/12, rounded
    result = _in_a_fresh_process(build.config_header, variant, f"""
        params = ffi.new("pid_params_t *", {host.params_values(params_, [build.layout])!r})
        state = ffi.new("pid_state_t *")
        lib.pid_init_l0(state, params)
        print([lib.pid_step_l0(state, 0, measurement) for measurement in (0, 1, 1, -300, 300)])
    """)
    assert result.returncode == 0, result.stderr
    expected = model.run(build.layout, params_, [(0, 0), (0, 1), (0, 1), (0, -300), (0, 300)])
    assert result.stdout.strip() == str(expected)


def test_random_parameters_cover_the_accepted_range() -> None:
    # The simavr tests draw parameters this way; make sure the extremes really occur.
    generator = random.Random(7)
    drawn = [vectors.random_params(generator) for _ in range(2000)]
    assert any(p.p_factor == 32767 for p in drawn) and any(p.i_factor == 0 for p in drawn)
    assert any(p.integral_max == INTEGRAL_LIMIT for p in drawn) and any(p.filter_factor == 65535 for p in drawn)
    assert any(p.output_min == -32768 and p.output_max == 32767 for p in drawn)


# Features, behaviourally, in the example's layout (P = 256: Kp = 2; I = 13107: Ki·T = 0.4 in 2^-15
# counts; D = 512: Kd/T = 4; output 0..1023; integral limits 0..1023 counts).
EXAMPLE = PidParams(256, 13107, 512, 0, 1023, 0, 1023 << 15)
EXAMPLE_LAYOUT = Layout(integral_shift_down=8)


def test_manual_mode_tracks_and_returns_without_a_bump(host_build: HostBuild) -> None:
    controller = host.HostPid(host_build.module, EXAMPLE)
    controller.steps([600] * 50, [400] * 50)
    controller.set_manual(300)
    assert controller.steps([600] * 20, [580] * 20) == [300] * 20
    # Tracking: the integral is what makes P + integral give 300 at e = 20, that is (300 − 40)·2^15.
    assert controller.integral == (300 - 2 * 20) << 15
    controller.set_automatic()
    # Back in automatic, the first output is 300 plus one step of integral action (0.4·20 = 8), no jump.
    assert controller.step(600, 580) == 308
    # Manual values beyond the output limits are clamped to them.
    controller.set_manual(5000)
    assert controller.step(600, 580) == 1023


# The step at which new parameters take effect outputs what the old gains give (within the new limits),
# and the new gains act from the next step. Worked by hand for the example layout (factors x 2^7, the
# integral x 2^15, out = floor((P + D + floor(integral / 2^8) + 64) / 2^7)):
# - td 0.02 -> 0.03 (D 512 -> 768), output ±1000, after (0, 0) three times, then (0, 10) twice:
#   change step, old gains: P = 256·−10 = −2560, D = 512·(0 − 10) = −5120, integral = 13107·−10 = −131070,
#   floor(−131070 / 256) = −512; (−2560 − 5120 − 512 + 64) / 128 = −63.5 -> −64 (the new D would give −84).
#   Next, new gains: D = 768·(10 − 10) = 0, integral −262140 -> −1024; (−2560 − 1024 + 64) / 128 -> −28.
# - ti 0.05 -> 0.1 (I 13107 -> 6554), output 0..1023, (600, 550) once, then three more:
#   first: P = 12800, integral 655350 -> 2559; (12800 + 2559 + 64) / 128 = 120.5 -> 120.
#   change step, old I: integral 1310700 -> 5119; (12800 + 5119 + 64) / 128 -> 140 (the new I: 130).
#   next, new I: 1310700 + 6554·50 = 1638400 -> 6400; (12800 + 6400 + 64) / 128 = 150.5 -> 150;
#   then 1966100 -> 7680 (7680.08); (12800 + 7680 + 64) / 128 = 160.5 -> 160.
# - the same with output_max and the integral's limit lowered to 130 at the change: the old gains'
#   140 is held to the new 130; the integral (1310700, below 130·2^15) and the flags keep conditional
#   integration: e > 0 at the limit, so the next steps hold the integral and stay at 130.
BUMPLESS_CASES = {
    "derivative": (dataclasses.replace(EXAMPLE, output_min=-1000, output_max=1000, integral_min=-1000 << 15,
                                       integral_max=1000 << 15),
                   {"d_factor": 768}, [(0, 0)] * 3, [(0, 10), (0, 10)], [-64, -28]),
    "integral": (EXAMPLE, {"i_factor": 6554}, [(600, 550)], [(600, 550)] * 3, [140, 150, 160]),
    "limits": (EXAMPLE, {"i_factor": 6554, "output_max": 130, "integral_max": 130 << 15}, [(600, 550)],
               [(600, 550)] * 3, [130, 130, 130]),
}


@pytest.mark.parametrize("case", sorted(BUMPLESS_CASES))
def test_a_change_takes_effect_after_the_step_that_outputs_the_old_gains(host_build: HostBuild, case: str) -> None:
    before, change, history, after, expected = BUMPLESS_CASES[case]
    new = dataclasses.replace(before, **change)
    for controller in (host.HostPid(host_build.module, before), model.Pid(EXAMPLE_LAYOUT, before)):
        for sample in history:
            controller.step(*sample)
        controller.set_params(new)
        assert [controller.step(*sample) for sample in after] == expected, type(controller).__name__


def test_gain_change_is_bumpless(host_build: HostBuild) -> None:
    controller = host.HostPid(host_build.module, EXAMPLE)
    reference = host.HostPid(host_build.module, EXAMPLE)
    for pid in (controller, reference):
        pid.steps([600] * 30, [550] * 30)
    stronger = dataclasses.replace(EXAMPLE, p_factor=768)  # Kp 2 -> 6
    controller.set_params(stronger)
    # Same inputs: the change's step outputs the old gains' value, and the integral then absorbs the
    # change of Kp·e, so with the same inputs (D = 0, the same I) the outputs stay those of the old gains.
    assert controller.steps([600] * 5, [550] * 5) == reference.steps([600] * 5, [550] * 5)
    # Re-initialising instead (AVR221's only way) jumps: the integral restarts from 0.
    reference_restart = host.HostPid(host_build.module, stronger)
    assert abs(reference_restart.step(600, 550) - reference.step(600, 550)) > 100


CHANGES = {"full": 300, "quick": 40}[PROFILE]


def test_every_gain_changing_with_moving_inputs_outputs_the_old_gains_first(host_build: HostBuild) -> None:
    """Random old and new gains with the same limits and random inputs: at the change the output is the one
    of a twin that never changed, on the host and in the model alike."""
    generator = random.Random("gain changes")
    failures = []
    for _ in range(CHANGES):
        old = vectors.random_params(generator)
        new = dataclasses.replace(vectors.random_params(generator), output_min=old.output_min,
                                  output_max=old.output_max, integral_min=old.integral_min,
                                  integral_max=old.integral_max)
        history = vectors.random_samples(generator.getrandbits(32), generator.randint(1, 40))
        sample = vectors.random_samples(generator.getrandbits(32), 1)[0]
        for make in (lambda parameters: host.HostPid(host_build.module, parameters),
                     lambda parameters: model.Pid(EXAMPLE_LAYOUT, parameters)):
            changed, twin = make(old), make(old)
            for pid in (changed, twin):
                for point in history:
                    pid.step(*point)
            changed.set_params(new)
            if changed.step(*sample) != twin.step(*sample):
                failures.append((old, new, history, sample))
    assert failures == []


def test_reverse_action_mirrors_direct_action() -> None:
    direct, reverse = EXAMPLE_LAYOUT, dataclasses.replace(EXAMPLE_LAYOUT, reverse=True)
    generator = random.Random(5)
    for _ in range(50):
        parameters = vectors.random_params(generator)
        samples = [(max(-32767, s), max(-32767, m)) for s, m in vectors.random_samples(generator.getrandbits(32), 64)]
        mirrored = [(-s, -m) for s, m in samples]
        assert model.run(reverse, parameters, samples) == model.run(direct, parameters, mirrored)
    # A cooling loop: measurement 100 above the setpoint raises the output, by Kp·100 plus one
    # step of integral: (256·100 + floor(13107·100 / 2^8) + 64) >> 7 = (25600 + 5119 + 64) >> 7 = 240.
    assert model.run(reverse, EXAMPLE, [(500, 600)]) == [240]
    assert model.run(direct, EXAMPLE, [(500, 600)]) == [0]


def test_setpoint_weight_zero_removes_the_proportional_kick() -> None:
    on_error, on_measurement = EXAMPLE_LAYOUT, dataclasses.replace(EXAMPLE_LAYOUT, setpoint_weight_p="zero")
    no_integral = dataclasses.replace(EXAMPLE, i_factor=0, output_min=-1023)
    step = [(0, 0)] * 3 + [(500, 0)] * 3
    assert model.run(on_error, no_integral, step)[3] == 1000  # Kp·500 = 1000 at once
    assert model.run(on_measurement, no_integral, step)[3] == 0  # b = 0: only the integral would act


def test_derivative_filter_smooths_measurement_noise() -> None:
    # D alone (Kd/T = 4, factor 512) on ±8 counts of noise around 500: with N = 8 (Td/N = 2.5 ms,
    # filter factor 65536·0.01/0.0125 = 52429) the output swings less than without the filter.
    unfiltered = EXAMPLE_LAYOUT
    filtered = dataclasses.replace(EXAMPLE_LAYOUT, derivative_filter=True)
    parameters = dataclasses.replace(EXAMPLE, p_factor=0, i_factor=0, output_min=-1023, filter_factor=52429)
    generator = random.Random(11)
    samples = [(500, 500 + generator.randint(-8, 8)) for _ in range(2000)]

    def spread(layout: Layout) -> float:
        outputs = model.run(layout, parameters, samples)
        mean = sum(outputs) / len(outputs)
        return (sum((u - mean) ** 2 for u in outputs) / len(outputs)) ** 0.5

    assert spread(filtered) < 0.85 * spread(unfiltered)
    # A measurement step: the unfiltered D kicks by all of 4·(−10) = −40 counts at once, the filtered
    # one by 0.8 of it first (floor((−5120·52429) / 2^16) = −4097 in 1/128 counts -> −32).
    step = [(500, 500)] * 3 + [(500, 510)] * 3
    assert model.run(unfiltered, parameters, step)[3] == -40
    assert model.run(filtered, parameters, step)[3] == (-4097 + 64) >> 7 == -32
