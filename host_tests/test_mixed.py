"""Several controllers in one firmware: their names, one copy of the code per layout, and each controller
bit-exact to the model on the host (plain and UBSan) and in simavr while the others run beside it."""

from __future__ import annotations

import random
import re
import subprocess
import tomllib
from pathlib import Path

import pytest

from avrpid import model
from avrpid.gen import config, factors, header
from avrpid.model import Layout, PidParams
from avrpid.sim import vectors
from avrpid.targets import avrbuild, host, simavr
from avrpid.targets.avrbuild import Target
from avrpid.targets.paths import BUILD, INCLUDE, LIBRARY_SOURCES
from modes import run_interleaved
from support import LAYOUT_TARGETS, MIXED_LABEL, PROFILE, generated_header, random_steps

MIXED = {path.stem: path for path in sorted((Path(__file__).parent / "mixed").glob("*.toml"))}
#: Distinct layouts of each file, worked out from its tables: cascade's PI (kernel) and filtered PID
#: (C) differ; the three zones share features and, here, scaling; four_layouts differs in direction,
#: weights and anti-windup; sixteen's filtered PIDs and PIs, each with a 32- and a 64-bit integral, are
#: four feature sets, and more scalings than a header holds fixed, so every one is run-time data;
#: five_pis keeps three scalings fixed for the kernel and gives the other two a run-time layout.
EXPECTED_LAYOUTS = {"cascade": 2, "zones": 1, "four_layouts": 4, "sixteen": 4, "five_pis": 4}
SCRIPTS = {"full": 12, "quick": 3}[PROFILE]
SAMPLES_PER_SCRIPT = {"full": 1200, "quick": 300}[PROFILE]


def controllers(name: str) -> list[factors.Derived]:
    return factors.derive_all(config.parse_controllers(MIXED[name].read_text(), name))


def mixed_header(name: str) -> Path:
    return generated_header(f"mixed/{name}", MIXED[name])


def test_the_files_cover_what_the_tests_assume() -> None:
    assert set(MIXED) == set(EXPECTED_LAYOUTS)


def test_controllers_of_one_feature_set_share_a_layout_whatever_their_scaling() -> None:
    """Sixteen controllers with different gains and sample periods: as many layouts as feature sets, each
    controller's scaling its own, in its parameters."""
    derived = controllers("sixteen")
    layouts, named = header.controllers_of(derived)
    assert len(derived) == 16 and len({item.layout.scaling for item in derived}) > 4
    features = {layout.features for layout in layouts}
    assert len(layouts) == len(features) == 4 and not any(layout.fixed_scaling for layout in layouts)
    for controller in named:
        assert layouts[controller.layout_index].derivative_filter == controller.derived.layout.derivative_filter


@pytest.mark.parametrize("name", sorted(MIXED))
def test_a_fixed_layout_runs_only_controllers_of_its_own_scaling(name: str) -> None:
    """A controller on a layout with its scaling compiled in has exactly that scaling, so the factors mean
    what they were computed for; every other controller's scaling goes with its parameters."""
    layouts, named = header.controllers_of(controllers(name))
    for controller in named:
        layout = layouts[controller.layout_index]
        if layout.fixed_scaling:
            assert layout.scaling == controller.derived.layout.scaling, controller.name
        assert controller.derived.params.scaling == controller.derived.layout.scaling


def test_fixed_and_run_time_layouts_of_the_kernels_features_share_a_firmware() -> None:
    layouts, _ = header.controllers_of(controllers("five_pis"))
    kernel = [layout for layout in layouts if layout.kernel_features]
    assert len(kernel) == 4 and {layout.fixed_scaling for layout in kernel} == {True, False}


@pytest.mark.parametrize("name", sorted(MIXED))
def test_header_names_each_controller_and_shares_layouts(name: str) -> None:
    text = mixed_header(name).read_text()
    layouts, named = header.controllers_of(controllers(name))
    assert len(layouts) == EXPECTED_LAYOUTS[name]
    assert re.search(rf"^#define PID_LAYOUT_COUNT +{len(layouts)} ", text, re.MULTILINE)
    for controller in named:
        upper, lower, index = controller.name.upper(), controller.name, controller.layout_index
        assert re.search(rf"^#define PID_{upper}_PARAMS_INIT \{{ PID_{upper}_P_FACTOR, ", text, re.MULTILINE)
        assert re.search(rf"^#define PID_{upper}_LAYOUT +{index} ", text, re.MULTILINE)
        for action in header.LAYOUT_FUNCTIONS:
            assert f"#define pid_{lower}_{action} pid_{action}_l{index}\n" in text
        for action in ("set_automatic", "reset_integrator"):
            assert f"#define pid_{lower}_{action} pid_{action}\n" in text
    assert header.read_layouts(mixed_header(name)) == layouts


def _first_step_program(name: str, inputs: tuple[int, int]) -> str:
    """A C program that steps every controller once by its own names and prints the outputs."""
    lines = ['#include <stdio.h>', '#include "pid.h"', "int main(void)", "{"]
    for item in controllers(name):
        lower, upper = item.config.name, item.config.name.upper()
        lines += [f"    static pid_state_t {lower};", f"    static const pid_params_t {lower}_params = "
                  f"PID_{upper}_PARAMS_INIT;", f"    pid_{lower}_init(&{lower}, &{lower}_params);",
                  f'    printf("%d\\n", pid_{lower}_step(&{lower}, {inputs[0]}, {inputs[1]}));']
    return "\n".join([*lines, "    return 0;", "}", ""])


@pytest.mark.parametrize("name", sorted(MIXED))
def test_a_program_uses_every_controller_by_its_names(name: str, tmp_path: Path) -> None:
    inputs = (600, 450)
    source = tmp_path / "use.c"
    source.write_text(_first_step_program(name, inputs))
    config_header = mixed_header(name)
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Wconversion", "-Werror", f"-I{INCLUDE}",
                    f"-I{config_header.parent}", str(source), *map(str, LIBRARY_SOURCES), "-o", str(tmp_path / "use")],
                   check=True)
    printed = subprocess.run([str(tmp_path / "use")], capture_output=True, text=True, check=True).stdout.split()
    expected = [model.Pid(item.layout, item.params).step(*inputs) for item in controllers(name)]
    assert [int(value) for value in printed] == expected


def _lane_parameters(name: str, generator: random.Random) -> list[tuple[int, Layout, PidParams]]:
    """For each controller: its layout's index and layout, and its generated parameters or random ones."""
    layouts, named = header.controllers_of(controllers(name))
    return [(controller.layout_index, layouts[controller.layout_index],
             controller.derived.params if generator.random() < 0.5 else vectors.random_params(generator))
            for controller in named]


@pytest.mark.parametrize("variant", host.VARIANTS)
@pytest.mark.parametrize("name", sorted(MIXED))
def test_every_controller_equals_the_model_on_the_host_while_the_others_run(name: str, variant: str) -> None:
    module = host.build(mixed_header(name), variant)  # type: ignore[arg-type]
    generator = random.Random(f"mixed-host-{name}-{variant}")
    failures = []
    for _ in range(SCRIPTS):
        lanes = [(host.HostPid(module, params, index), model.Pid(layout, params))
                 for index, layout, params in _lane_parameters(name, generator)]
        samples = vectors.random_samples(generator.getrandbits(32), SAMPLES_PER_SCRIPT)
        failures.append(run_interleaved(lanes, samples, generator))  # type: ignore[arg-type]
        random_steps[f"host-{variant}{MIXED_LABEL}{name}"] += len(samples)
    assert [failure for failure in failures if failure] == []


class _RunnerLane:
    """One controller of a simavr firmware: every call first selects its layout's functions and its state."""

    def __init__(self, runner: simavr.VectorRunner, index: int, slot: int) -> None:
        self._runner, self._index, self._slot = runner, index, slot

    def __getattr__(self, name: str) -> object:
        self._runner.select_layout(self._index, self._slot)
        return getattr(self._runner, name)


#: Two int64 layouts (weights, back-calculation) and two kernels do not fit the ATtiny85's 8 KB of flash.
TOO_LARGE = {("four_layouts", "attiny85"), ("sixteen", "attiny85"), ("five_pis", "attiny85")}


@pytest.mark.simavr
@pytest.mark.parametrize(("name", "target"), [(name, target) for name in sorted(MIXED) for target in LAYOUT_TARGETS
                                              if (name, target.mcu) not in TOO_LARGE],
                         ids=lambda case: case.slug if isinstance(case, Target) else case)
def test_every_controller_equals_the_model_on_target_while_the_others_run(name: str, target: Target) -> None:
    runner = simavr.VectorRunner(target, mixed_header(name))
    generator = random.Random(f"mixed-simavr-{name}-{target.slug}")
    failures = []
    for _ in range(SCRIPTS):
        lanes = []
        for slot, (index, layout, params) in enumerate(_lane_parameters(name, generator)):
            lane = _RunnerLane(runner, index, slot)
            lane.init(params)  # type: ignore[attr-defined]
            lanes.append((lane, model.Pid(layout, params)))
        samples = vectors.random_samples(generator.getrandbits(32), SAMPLES_PER_SCRIPT)
        failures.append(run_interleaved(lanes, samples, generator))  # type: ignore[arg-type]
        random_steps[f"simavr-{target.slug}{MIXED_LABEL}{name}"] += len(samples)
    assert [failure for failure in failures if failure] == []


def _alone(name: str, controller: str) -> Path:
    """A single-controller configuration file with one controller of a mixed file, as a user would write it."""
    document = tomllib.loads(MIXED[name].read_text())
    tables = document["controller"][controller]
    lines = []
    for table, values in tables.items():
        lines.append(f"[{table}]")
        lines += [f"{key} = {value!r}".replace("'", '"') for key, value in values.items()]
    path = BUILD / "test" / "mixed" / f"{name}_{controller}_alone" / "config.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.simavr
@pytest.mark.parametrize(("name", "target"), [(name, Target(mcu, "-Os")) for name in ("cascade", "four_layouts")
                                              for mcu in ("atmega328p", "attiny85") if (name, mcu) not in TOO_LARGE],
                         ids=lambda case: case.slug if isinstance(case, Target) else case)
def test_each_controller_of_a_mixed_firmware_takes_the_cycles_it_takes_alone(name: str, target: Target) -> None:
    """simavr counts are exact, so "as fast as alone" is equality of every call's count on one workload."""
    mixed = simavr.VectorRunner(target, mixed_header(name))
    _, named = header.controllers_of(controllers(name))
    for controller in controllers(name):
        alone = simavr.VectorRunner(target, generated_header(f"mixed/{name}_{controller.config.name}_alone",
                                                            _alone(name, controller.config.name)))
        mixed.select_layout(next(item.layout_index for item in named if item.name == controller.config.name))
        assert alone.layout == mixed.layout
        counts = []
        for runner in (mixed, alone):
            runner.take_cycles()
            for gain_set in vectors.GAIN_SETS:
                runner.run(gain_set.params, vectors.corner_samples())
            counts.append(runner.take_cycles())
        assert counts[0] == counts[1] and counts[0].calls > 0, controller.config.name


def test_controllers_of_one_layout_share_one_copy_of_the_code() -> None:
    elf = avrbuild.vector_runner(Target("atmega328p", "-Os"), mixed_header("zones"))
    names = set(avrbuild.symbols(elf))
    assert {"pid_step_l0", "pid_init_l0", "pid_set_params_l0"} <= names
    assert not any(name.endswith("_l1") for name in names)


#: The files whose layouts mix the kernel's features with others.
MIXING_KINDS = ("cascade", "four_layouts", "sixteen")


@pytest.mark.parametrize("name", MIXING_KINDS)
def test_layouts_of_one_firmware_share_all_but_their_arithmetic(name: str) -> None:
    """Each layout's pid_init and pid_set_params, and the mode-change step of each layout with the
    kernel's features, pass its facts to one shared implementation; only the steps and the other
    layouts' mode-change steps are per layout."""
    elf = avrbuild.vector_runner(Target("atmega328p", "-Os"), mixed_header(name))
    symbols = avrbuild.symbols(elf)
    layouts, _ = header.controllers_of(controllers(name))
    kernel = [index for index, layout in enumerate(layouts) if layout.kernel_features]
    assert kernel and len(kernel) < len(layouts)  # the files mix both kinds
    for index in range(len(layouts)):
        for entry in ("pid_init", "pid_set_params", "pid_set_manual"):
            assert symbols[f"{entry}_l{index}"].size <= 24, (entry, index)
        assert (symbols[f"pid_step_special_l{index}"].size <= 16) == (index in kernel), index
    copies = [symbol.split(".")[0] for symbol in symbols]
    for shared in ("init_any_layout", "set_params_any_layout", "set_manual_any_layout", "step_special_kernel_layout"):
        assert copies.count(shared) == 1, shared
    per_layout = {re.sub(r"_l\d$", "", symbol) for symbol in copies if re.search(r"_l\d$", symbol)}
    # The P term of a layout whose scaling is run-time data, for the step of a change of scaling, is that
    # layout's arithmetic too.
    assert per_layout <= {"pid_init", "pid_set_params", "pid_set_manual", "pid_step", "pid_automatic_step",
                          "pid_step_special",
                          "proportional_derivative", "limited_terms", "add_scaled", "kernel_layout",
                          "proportional_term", "kernel_proportional_term"}, per_layout
    # A kernel layout's facts for the shared step are data: a few bytes, not code (its step, its shifts and
    # options, and beside layouts whose scaling is run-time data, its P term for a change of scaling).
    assert all(symbols[name].size <= 9 for name in symbols if name.startswith("kernel_layout_l"))
