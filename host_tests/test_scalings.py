"""Every sum scaling F = 0..13, each term shift, both directions and both kernel P weights, bit-exact.

The generator picks a layout per configuration, so the configurations under test reach only some of
the scalings that pid.c and the kernel assemble differently (the output extraction differs with F mod 8
and F div 8, the terms' byte shifts with 0, 8 or 16). Here the layout is set directly in the header;
the factors and limits come from random parameter sets, as in the other bit-exactness tests.
"""

from __future__ import annotations

import dataclasses
import random
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from avrpid import model
from avrpid.gen import config, factors, header
from avrpid.model import SUM_SHIFT_MAX, WIDE_KERNEL_SHIFTS, Layout, PidParams
from avrpid.sim import vectors
from avrpid.targets import avrbuild, host, simavr
from avrpid.targets.avrbuild import Target
from avrpid.targets.paths import AVR_LIBRARY_SOURCES, BUILD, INCLUDE
from modes import run_script
from support import PROFILE, SCALING_LABEL, calls, mnemonics, random_steps

SHIFTS = (0, 8, 16)
#: F = 0..13; over them each term takes each byte shift, and direction and P weight take all four pairs.
SCALINGS = [Layout(sum_shift=shift, p_shift_down=SHIFTS[shift % 3], d_shift_down=SHIFTS[shift // 3 % 3],
                   integral_shift_down=SHIFTS[(shift + 1) % 3], reverse=shift % 2 == 1,
                   setpoint_weight_p="zero" if shift % 4 >= 2 else "one")
            for shift in range(SUM_SHIFT_MAX + 1)]
#: 48-bit integrals (a 64-bit one shifted down by 8 or 16), which the kernel runs too: each shift with
#: each direction and P weight, and the terms' byte shifts around them.
WIDE_KERNEL_SCALINGS = [
    Layout(sum_shift=11, integral_shift_down=16, wide_integral=True),
    Layout(sum_shift=3, p_shift_down=8, d_shift_down=16, integral_shift_down=8, wide_integral=True, reverse=True,
           setpoint_weight_p="zero"),
    Layout(sum_shift=13, p_shift_down=16, d_shift_down=8, integral_shift_down=16, wide_integral=True,
           reverse=True),
    Layout(sum_shift=0, integral_shift_down=8, wide_integral=True, setpoint_weight_p="zero"),
]
#: Scalings beyond the kernel's: terms shifted by any number of bits, and 64-bit integrals (their
#: limits in the sum's units), with every feature around them. These run the C on every build.
GENERAL_SCALINGS = [
    Layout(sum_shift=0, p_shift_down=21, d_shift_down=0, integral_shift_down=31, wide_integral=True),
    Layout(sum_shift=5, p_shift_down=3, d_shift_down=13, integral_shift_down=11),
    Layout(sum_shift=13, p_shift_down=1, d_shift_down=7, integral_shift_down=19, wide_integral=True, reverse=True,
           setpoint_weight_p="zero"),
    Layout(sum_shift=2, p_shift_down=9, d_shift_down=4, integral_shift_down=32, wide_integral=True,
           setpoint_weight_p="fraction", setpoint_weight_d="fraction", derivative_filter=True, back_calculation=True),
    Layout(sum_shift=7, integral_shift_down=22, wide_integral=True),
    Layout(sum_shift=0, p_shift_down=5, d_shift_down=2, integral_shift_down=12, reverse=True, derivative_filter=True,
           back_calculation=True),
]
#: The C on the host under gcc's and clang's UBSan; in simavr the kernel with and without MUL, and the 328P's
#: portable C.
BUILDS = ("host-ubsan", "host-clang-ubsan", Target("atmega328p", "-Os"), Target("attiny85", "-Os"),
          Target("atmega328p", "-Os", portable_c=True))
PARAMETER_SETS = {"full": 40, "quick": 3}[PROFILE]  # 40 × 256 random steps: a layout's required count
STEPS_PER_SET = 256
# Any configuration serves: only the layout and integral limits small enough for every F matter.
_BASE = "[pid]\nsample_period = 1.0\nkp = 1.0\nti = 1.0\ntd = 1.0\n[output]\nmin = 0\nmax = 1\n"


def _name(layout: Layout) -> str:
    direction = "reverse" if layout.reverse else "direct"
    marks = (("_wide", layout.wide_integral), ("_filter", layout.derivative_filter),
             ("_tracking", layout.back_calculation), ("_weights", layout.setpoint_weight_d == "fraction"))
    features = "".join(name for name, present in marks if present) + ("" if layout.fixed_scaling else "_run_time")
    return (f"F{layout.sum_shift}_p{layout.p_shift_down}_d{layout.d_shift_down}_i{layout.integral_shift_down}"
            f"_{direction}_b{'0' if layout.setpoint_weight_p == 'zero' else '1'}{features}")


def scaling_header(layout: Layout) -> Path:
    """pid_config.h with ``layout`` forced (the base configuration has I and D action, like it)."""
    derived = dataclasses.replace(factors.derive(config.parse(_BASE, "scaling test")), layout=layout,
                                  integral_limits=(0, 1))
    output = BUILD / "test" / "scalings" / _name(layout) / "pid_config.h"
    text = header.render(derived, f"# host_tests/test_scalings.py: {_name(layout)}\n")
    header.write_if_changed(output, text, create_directory=True)
    return output


def test_the_scalings_cover_every_shape() -> None:
    assert sorted(layout.sum_shift for layout in SCALINGS) == list(range(SUM_SHIFT_MAX + 1))
    for shift in ("p_shift_down", "d_shift_down", "integral_shift_down"):
        assert {getattr(layout, shift) for layout in SCALINGS} == set(SHIFTS)
    assert {(layout.reverse, layout.setpoint_weight_p) for layout in SCALINGS} == {
        (False, "one"), (True, "one"), (False, "zero"), (True, "zero")}
    assert all(layout.runs_assembly_kernel for layout in SCALINGS + WIDE_KERNEL_SCALINGS)
    assert {(layout.integral_shift_down, layout.reverse, layout.setpoint_weight_p)
            for layout in WIDE_KERNEL_SCALINGS} >= {(8, True, "zero"), (16, False, "one"), (16, True, "one"),
                                                    (8, False, "zero")}
    assert not any(layout.runs_assembly_kernel for layout in GENERAL_SCALINGS)


def _assembled(elf: Path) -> bool:
    """Whether the ELF's pid_step_l0 is the assembly kernel: its products are inline MULs, where the C
    calls libgcc's multiply helpers."""
    code = [instruction.text for instruction in avrbuild.instructions(elf, "pid_step_l0")]
    return "mul" in mnemonics(code) and not calls(code)


@pytest.mark.parametrize("layout", SCALINGS + WIDE_KERNEL_SCALINGS + GENERAL_SCALINGS, ids=_name)
def test_the_firmware_assembles_the_kernel_exactly_where_the_model_says(layout: Layout) -> None:
    """pid_internal.h decides which layouts the kernel runs, avrpid.model says the same for the tables."""
    elf = avrbuild.vector_runner(Target("atmega328p", "-Os"), scaling_header(layout))
    assert _assembled(elf) == layout.runs_assembly_kernel


def _fresh_controllers(build: str | Target, config_header: Path) -> Callable[[PidParams], Any]:
    """A function giving a freshly initialised controller of ``build`` for a parameter set."""
    if isinstance(build, Target):
        runner = simavr.VectorRunner(build, config_header)

        def fresh(parameters: PidParams) -> simavr.VectorRunner:
            runner.init(parameters)
            return runner
        return fresh
    module = host.build(config_header, build.removeprefix("host-"))  # type: ignore[arg-type]
    return lambda parameters: host.HostPid(module, parameters)


@pytest.mark.simavr
@pytest.mark.parametrize("build", BUILDS, ids=lambda build: build if isinstance(build, str) else build.slug)
@pytest.mark.parametrize("layout", SCALINGS + WIDE_KERNEL_SCALINGS + GENERAL_SCALINGS, ids=_name)
def test_every_scaling_equals_the_model(layout: Layout, build: str | Target) -> None:
    """Corners and random parameter sets, with mode and gain changes interleaved."""
    config_header = scaling_header(layout)
    assert header.read_layout(config_header) == layout
    fresh = _fresh_controllers(build, config_header)
    label = f"{f'simavr-{build.slug}' if isinstance(build, Target) else build}-{SCALING_LABEL}{_name(layout)}"
    generator = random.Random(f"scaling-{label}")
    failures = [run_script(fresh(gain_set.params), layout, gain_set.params, vectors.corner_samples(), generator)
                for gain_set in vectors.GAIN_SETS]
    for _ in range(PARAMETER_SETS):
        parameters = vectors.random_params(generator)
        samples = vectors.random_samples(generator.getrandbits(32), STEPS_PER_SET)
        failures.append(run_script(fresh(parameters), layout, parameters, samples, generator))
        random_steps[label] += len(samples)
    assert [failure for failure in failures if failure] == []


#: Layouts whose scaling is each controller's, which the C runs on every build: the kernel's features
#: both ways round, and every other feature, with 32- and 64-bit integrals.
RUN_TIME_SCALINGS = [
    Layout(fixed_scaling=False),
    Layout(fixed_scaling=False, wide_integral=True, reverse=True, setpoint_weight_p="zero"),
    Layout(fixed_scaling=False, setpoint_weight_p="fraction", setpoint_weight_d="fraction", derivative_filter=True,
           back_calculation=True),
    Layout(fixed_scaling=False, wide_integral=True, reverse=True, derivative_filter=True, setpoint_weight_d="one"),
]


@pytest.mark.simavr
@pytest.mark.parametrize("build", BUILDS, ids=lambda build: build if isinstance(build, str) else build.slug)
@pytest.mark.parametrize("layout", RUN_TIME_SCALINGS, ids=_name)
def test_every_run_time_scaling_equals_the_model(layout: Layout, build: str | Target) -> None:
    """Each parameter set brings its own scaling, now and then out of range; the scripts change the gains
    within it (accepted) and to another (refused, nothing changes)."""
    config_header = scaling_header(layout)
    assert header.read_layout(config_header) == layout and not layout.runs_assembly_kernel
    fresh = _fresh_controllers(build, config_header)
    label = f"{f'simavr-{build.slug}' if isinstance(build, Target) else build}-{SCALING_LABEL}{_name(layout)}"
    generator = random.Random(f"run-time-{label}")
    failures = []
    for _ in range(PARAMETER_SETS):
        parameters = dataclasses.replace(vectors.random_params(generator), scaling=vectors.random_scaling(generator))
        samples = vectors.random_samples(generator.getrandbits(32), STEPS_PER_SET)
        failures.append(run_script(fresh(parameters), layout, parameters, samples, generator))
        random_steps[label] += len(samples)
    assert [failure for failure in failures if failure] == []


#: At F = 0 a total equal to output_max is in range, not clamped, so the next step still integrates an
#: error that pushes up. P 0, D at its maximum and full-scale limits, inputs (0, 1), (0, 0), (100, 1):
#: the first step integrates −I into the clamp at 0; the second sums D = 32767·(1 − 0) = 32767, exactly
#: output_max; the third integrates 99·I and sums D = −32767 with the integral's share: with I = 100,
#: 9900 (−22867), or floor(9900 / 2^8) = 38 (−32729); with I = 32767 and a wide integral shifted by 16,
#: floor(3243933 / 2^16) = 49 (−32718). Clamped, the third step would hold the integral: −32767.
EXACTLY_AT_MAX = [
    (Layout(sum_shift=0), 100, -22867),
    (Layout(sum_shift=0, integral_shift_down=8), 100, -32729),
    (Layout(sum_shift=0, integral_shift_down=16, wide_integral=True), 32767, -32718),
]


@pytest.mark.simavr
@pytest.mark.parametrize("build", BUILDS, ids=lambda build: build if isinstance(build, str) else build.slug)
@pytest.mark.parametrize(("layout", "i_factor", "third"), EXACTLY_AT_MAX, ids=lambda item: _name(item)
                         if isinstance(item, Layout) else str(item))
def test_a_total_exactly_at_output_max_is_not_clamped(layout: Layout, i_factor: int, third: int,
                                                       build: str | Target) -> None:
    parameters = PidParams(0, i_factor, 32767, -32767, 32767, 0, 1 << 20)
    samples = [(0, 1), (0, 0), (100, 1)]
    expected = [0, 32767, third]
    assert model.run(layout, parameters, samples) == expected
    controller = _fresh_controllers(build, scaling_header(layout))(parameters)
    if isinstance(controller, simavr.VectorRunner):
        assert controller.steps(samples) == expected
    else:
        assert [controller.step(setpoint, measurement) for setpoint, measurement in samples] == expected


KERNEL_SOURCE = next(path for path in AVR_LIBRARY_SOURCES if path.suffix == ".S")
#: The kernel's longest code before the output stage (8-bit shifts take one instruction more than
#: 16-bit ones, and reverse action with proportional on measurement adds three negations).
LONGEST = {"p_shift_down": 8, "d_shift_down": 8, "reverse": True, "setpoint_weight_p": "zero"}


@pytest.mark.simavr
@pytest.mark.parametrize("mcu", ["atmega328p", "attiny85"])
def test_the_kernel_links_at_every_scaling_in_its_longest_form(mcu: str, tmp_path: Path) -> None:
    """AVR branches reach only ±64 words; the linker says when one does not. Linking the kernel alone
    is quick enough to try every F with every integral shift and width, at its longest otherwise."""
    failures = []
    integrals = [(shift, False) for shift in SHIFTS] + [(shift, True) for shift in WIDE_KERNEL_SHIFTS]
    for shift in range(SUM_SHIFT_MAX + 1):
        for integral_shift, wide in integrals:
            layout = Layout(sum_shift=shift, integral_shift_down=integral_shift, wide_integral=wide,
                            **LONGEST)  # type: ignore[arg-type]
            config_header = scaling_header(layout)
            linked = subprocess.run(
                ["avr-gcc", f"-mmcu={mcu}", "-nostdlib", "-nostartfiles", f"-I{INCLUDE}", f"-I{config_header.parent}",
                 "-Wl,--defsym,pid_step_special_l0=0", str(KERNEL_SOURCE), "-o", str(tmp_path / "kernel.elf")],
                capture_output=True, text=True, check=False)
            if linked.returncode:
                failures.append(f"{_name(layout)}: {linked.stderr.strip()}")
    assert failures == []
