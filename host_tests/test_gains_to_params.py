"""pid_params_from_gains() against its specification, avrpid.gen.gains_to_params, and against the generator.

The C takes single floats; the specification and the generator get the exact values of the same floats.
Every comparison is of integers, bit for bit: the status, every factor, the limits and the scaling.
"""

from __future__ import annotations

import random
import re
import subprocess
import sys
from dataclasses import fields, replace
from pathlib import Path

import pytest

from avrpid.gen import cli, factors, gains_to_params, header
from avrpid.gen import config as gen_config
from avrpid.gen.gains_to_params import GainsError, PhysicalGains
from avrpid.model import Layout, PidParams
from avrpid.sim import vectors
from avrpid.targets import host, simavr
from avrpid.targets.avrbuild import Target
from avrpid.targets.paths import BUILD, DEFAULT_CONFIG
from support import PROFILE

#: The feature sets, each as the configuration whose header compiles it; their gains do not matter here.
FEATURE_SETS = {
    "every_feature": """
[pid]
sample_period = 0.002
kp = 3.0
ti = 0.4
td = 0.01
n = 10
b = 0.7
c = 0.3
scaling = "run-time"
[anti_windup]
method = "back-calculation"
tt = 0.05
[output]
min = -1000
max = 1000
""",
    "filtered_pid": """
[pid]
sample_period = 0.001
kp = 0.45
ti = 0.30
td = 0.004
n = 10
scaling = "run-time"
[output]
min = -1000
max = 1000
""",
    "pid": """
[pid]
sample_period = 0.01
kp = 2.0
ti = 0.05
td = 0.02
scaling = "run-time"
[output]
min = 0
max = 1023
""",
    "reverse_pi_on_measurement": """
[pid]
sample_period = 0.1
kp = 0.8
ti = 20.0
b = 0
direction = "reverse"
scaling = "run-time"
[anti_windup]
method = "back-calculation"
[output]
min = -500
max = 500
""",
    # The shipped example: its scaling is compiled in (the assembly kernel's), so the gains are
    # quantised at it.
    "fixed_pid": DEFAULT_CONFIG.read_text(encoding="utf-8"),
}
#: Random points per feature set on the host: 5 sets, over 10 000 in all.
POINTS = 2400 if PROFILE == "full" else 300
SIMAVR_POINTS = 60 if PROFILE == "full" else 12


def feature_header(name: str) -> Path:
    directory = BUILD / "test" / "gains" / name
    directory.mkdir(parents=True, exist_ok=True)
    source = directory / "config.toml"
    source.write_text(FEATURE_SETS[name])
    cli.generate(source, directory / "pid_config.h")
    return directory / "pid_config.h"


def specified(gains: PhysicalGains, layout: Layout) -> tuple[int, PidParams | None]:
    try:
        return 0, gains_to_params.params_from_gains(gains, layout)
    except GainsError as error:
        return error.code, None


class HostGains:
    """pid_params_from_gains_l0() of one host build."""

    def __init__(self, config_header: Path, variant: host.Variant) -> None:
        module = host.build(config_header, variant)
        self.ffi, self.lib = module.ffi, module.lib
        self.layout = header.read_layouts(config_header)[0]
        self.fields = host.params_fields([self.layout])

    def __call__(self, gains: PhysicalGains) -> tuple[int, PidParams | None]:
        c_gains = self.ffi.new("pid_gains_t *", {field.name: int(value) if isinstance(value, bool) else value
                                                for field in fields(gains)
                                                for value in [getattr(gains, field.name)]})
        params = self.ffi.new("pid_params_t *")
        params.p_factor = 12345  # refused gains must leave it
        status = int(self.lib.pid_params_from_gains_l0(params, c_gains))
        if status:
            assert params.p_factor == 12345, "refused gains changed the parameters"
            return status, None
        scaling = gains_to_params.Scaling(params.scaling.sum_shift, params.scaling.p_shift_down,
                                          params.scaling.d_shift_down, params.scaling.integral_shift_down)
        return 0, PidParams(**{name: getattr(params, name) for name in self.fields}, scaling=scaling)


def comparable(params: PidParams | None, layout: Layout) -> PidParams | None:
    """The specification's result as a header of this layout holds it."""
    return None if params is None else host.header_params(params, [layout])


@pytest.fixture(scope="module", params=sorted(FEATURE_SETS))
def feature_set(request: pytest.FixtureRequest) -> tuple[str, Path]:
    return request.param, feature_header(request.param)


def test_error_codes_are_the_headers(feature_set: tuple[str, Path]) -> None:
    build = HostGains(feature_set[1], "plain")
    for name, (code, _) in gains_to_params.ERRORS.items():
        assert getattr(build.lib, name) == code, name


def test_random_points_bit_exact(feature_set: tuple[str, Path]) -> None:
    name, config_header = feature_set
    build = HostGains(config_header, "plain")
    rng = random.Random(f"gains-{name}")
    outcomes: dict[int, int] = {}
    for _ in range(POINTS):
        gains = vectors.random_gains(rng, build.layout)
        expected_status, expected = specified(gains, build.layout)
        status, params = build(gains)
        assert (status, params) == (expected_status, comparable(expected, build.layout)), gains
        outcomes[status] = outcomes.get(status, 0) + 1
    # The points reach the accepted domain and the refusals both. At a compiled scaling most random gains
    # do not fit, so fewer are accepted there.
    accepted = POINTS // (20 if build.layout.fixed_scaling else 2)
    assert outcomes.get(0, 0) > accepted and len(outcomes) >= 4, outcomes
    print(f"{name}: {POINTS} points, results {dict(sorted(outcomes.items()))}")


@pytest.mark.parametrize("variant", host.SANITIZED)
def test_sanitized_builds_agree(variant: host.Variant) -> None:
    config_header = feature_header("every_feature")
    build = HostGains(config_header, variant)
    rng = random.Random(f"gains-{variant}")
    for _ in range(POINTS // 4):
        gains = vectors.random_gains(rng, build.layout)
        expected_status, expected = specified(gains, build.layout)
        assert build(gains) == (expected_status, comparable(expected, build.layout)), gains


def edge_cases(layout: Layout) -> list[PhysicalGains]:
    """The generator's own edges: the shortest period, factors at 32767 and at rounding to 0, the coarse
    bound, integral spans at 2^29, the filter and the tracking at their ends, the smallest weights."""
    base = PhysicalGains(kp=2.0, ti=0.05 if layout.integral_action else 0.0,
                         td=0.02 if layout.derivative_action else 0.0, sample_period=0.01,
                         b={"zero": 0.0, "one": 1.0, "fraction": 0.5}[layout.setpoint_weight_p],
                         c={"zero": 0.0, "one": 1.0, "fraction": 0.25}[layout.setpoint_weight_d],
                         n=10.0 if layout.derivative_filter else 0.0,
                         tt=0.05 if layout.back_calculation else 0.0)
    cases = [base]
    for period in (9.999999747378752e-06, 1.0000000656873453e-05, 10.0, 3.4e38):
        cases.append(replace(base, sample_period=period))
    for kp in (32767.0, 32767.5, 32768.0, 65534.0, 2.0**-30, 2.0**-40, 2.0**-149, 1e-38, 3e38):
        cases.append(replace(base, kp=kp))
        cases.append(replace(base, kp=kp, allow_coarse=True))
    if layout.integral_action:
        for ti in (1e-5, 2.5e-3, 1e4, 1e30, 2.0**-149):
            cases.append(replace(base, ti=ti))
    if layout.derivative_action:
        for td in (2.0**-149, 1e-9, 1e4, 1e30):
            cases.append(replace(base, td=td))
            cases.append(replace(base, td=td, allow_coarse=True))
    if layout.derivative_filter:
        for n in (2.0**-149, 1e-30, 1e30, 3e38, 1.0):
            cases.append(replace(base, n=n))
    if layout.back_calculation:
        for tt in (0.01, 0.0099999998, 1e30, 0.0):
            cases.append(replace(base, tt=tt))
    if layout.setpoint_weight_p == "fraction":
        for b in (0.0, 2.0**-149, vectors.single(1 - 2**-24), 1.0):
            cases.append(replace(base, b=b))
            cases.append(replace(base, b=b, kp=30000.0, max_i_term=100))
    if layout.setpoint_weight_p != "one":
        # A share Kp·(1 − b) beyond 2^30 with an input bound of 0: the limit there is the output's own.
        zero = {"zero": 0.0, "fraction": 0.0}[layout.setpoint_weight_p]
        for inputs in ((0, 1023), (-1, 0)):
            cases.append(replace(base, kp=2.0**60, b=zero, input_min=inputs[0], input_max=inputs[1], max_i_term=100))
        cases.append(replace(base, kp=2.0**60, b=zero, output_min=-32768, output_max=-32767, max_i_term=1))
    for limits in ((-32768, 32767), (0, 1), (-1, 0), (32766, 32767)):
        cases.append(replace(base, output_min=limits[0], output_max=limits[1]))
    for max_i_term in (1, 32767, -1):
        cases.append(replace(base, max_i_term=max_i_term))
    cases.append(replace(base, input_min=5, input_max=5))
    return [vectors.single_gains(case) for case in cases]


def test_edge_cases_bit_exact(feature_set: tuple[str, Path]) -> None:
    build = HostGains(feature_set[1], "plain")
    for gains in edge_cases(build.layout):
        expected_status, expected = specified(gains, build.layout)
        assert build(gains) == (expected_status, comparable(expected, build.layout)), gains


def toml_of(gains: PhysicalGains, layout: Layout) -> str:
    """The configuration avrpid gen takes for the same values (floats written exactly)."""
    lines = ["[pid]", f"sample_period = {gains.sample_period!r}", f"kp = {gains.kp!r}", 'scaling = "run-time"']
    lines += [f"{key} = {getattr(gains, key)!r}" for key in ("ti", "td") if getattr(gains, key)]
    if layout.setpoint_weight_p != "one":
        lines.append(f"b = {gains.b!r}")
    if layout.setpoint_weight_d != "zero":
        lines.append(f"c = {gains.c!r}")
    if layout.derivative_filter:
        lines.append(f"n = {gains.n!r}")
    if layout.reverse:
        lines.append('direction = "reverse"')
    if layout.back_calculation:
        lines += ["[anti_windup]", 'method = "back-calculation"'] + ([f"tt = {gains.tt!r}"] if gains.tt else [])
    lines += ["[output]", f"min = {gains.output_min}", f"max = {gains.output_max}"]
    if gains.max_i_term:
        lines.append(f"max_i_term = {gains.max_i_term}")
    if (gains.input_min, gains.input_max) != (0, 0):
        lines += ["[input]", f"min = {gains.input_min}", f"max = {gains.input_max}"]
    return "\n".join(lines) + "\n"


def test_generator_writes_the_same_integers(feature_set: tuple[str, Path]) -> None:
    """The generator's quantisation of the same values, on the same features, is the device's."""
    name, config_header = feature_set
    build = HostGains(config_header, "plain")
    if build.layout.fixed_scaling:
        pytest.skip("the generator chooses a fixed layout's scaling itself; the device quantises at it")
    rng = random.Random(f"generator-{name}")
    compared = 0
    for _ in range(POINTS // 4):
        gains = vectors.random_gains(rng, build.layout)
        status, params = build(gains)
        if status:
            continue
        try:
            parsed = gen_config.parse(toml_of(gains, build.layout), "random")
        except gen_config.ConfigError:
            continue  # a value the file format checks more strictly (b with kp = 0, say)
        derived = factors.derive_run_time(parsed, build.layout.features, gains.allow_coarse)
        assert comparable(derived.params, build.layout) == params, gains
        compared += 1
    assert compared > POINTS // 8, compared


def test_avrpid_gen_header_matches(tmp_path: Path) -> None:
    """End to end: the header `avrpid gen` writes carries the integers the device computes."""
    config_header = feature_header("every_feature")
    build = HostGains(config_header, "plain")
    rng = random.Random("gen-cli")
    checked = 0
    while checked < 5:
        gains = vectors.random_gains(rng, build.layout)
        status, params = build(gains)
        source = tmp_path / "config.toml"
        source.write_text(toml_of(gains, build.layout))
        try:
            derived = factors.derive(gen_config.load(source), gains.allow_coarse)
        except gen_config.ConfigError:
            continue
        if status or derived.layout.features != build.layout.features:
            continue
        output = tmp_path / "pid_config.h"
        command = [sys.executable, "-m", "avrpid", "gen", str(source), "-o", str(output)]
        subprocess.run(command + (["--allow-coarse"] if gains.allow_coarse else []), check=True,
                       capture_output=True)
        text = output.read_text()
        for macro, value in (("P_FACTOR", params.p_factor), ("I_FACTOR", params.i_factor),
                             ("D_FACTOR", params.d_factor), ("FILTER_FACTOR", params.filter_factor),
                             ("TRACKING_FACTOR", params.tracking_factor),
                             ("INTEGRAL_MIN", params.integral_min)):
            assert re.search(rf"#define PID_{macro}\s+{value}L?\b", text), (macro, value)
        scaling = params.scaling
        assert f"{{ {scaling.sum_shift}, {scaling.p_shift_down}, {scaling.d_shift_down}, " \
               f"{scaling.integral_shift_down} }}" in text
        checked += 1


#: Where the device's results are checked. The function uses no multiply instruction, so a core without MUL
#: runs the same code; the ATtiny85's 8 KB do not hold it beside the harness and the rest of the library.
SIMAVR_CASES = [(Target("atmega328p", "-Os"), "every_feature"), (Target("atmega328p", "-O2"), "filtered_pid"),
                (Target("atmega328p", "-Os", portable_c=True), "pid")]


@pytest.mark.parametrize(("target", "name"), SIMAVR_CASES, ids=lambda value: getattr(value, "label", value))
def test_simavr_bit_exact(target: Target, name: str) -> None:
    runner = simavr.VectorRunner(target, feature_header(name), gains=True)
    layout = runner.layout
    rng = random.Random(f"simavr-gains-{target.label}")
    accepted = 0
    for _ in range(SIMAVR_POINTS):
        gains = vectors.random_gains(rng, layout)
        expected_status, expected = specified(gains, layout)
        status, params = runner.params_from_gains(gains)
        assert status == expected_status, gains
        if not status:
            assert params == comparable(expected, layout), gains
            accepted += 1
    assert accepted > SIMAVR_POINTS // 3
    assert runner.take_cycles().calls == SIMAVR_POINTS
