"""The Arduino library as `invoke arduino` packages it, and its example sketch compiled by arduino-builder
for the Uno and the Mega 2560, then run in simavr against avrpid.model."""

from __future__ import annotations

import json
import re
import shutil
import struct
import subprocess
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from invoke import Context, Exit

import tasks
from avrpid import __version__, model
from avrpid.gen import cli, gains_to_params, header
from avrpid.targets import arduino, avrbuild, simavr, toolchain
from avrpid.targets.arduino import Board
from avrpid.targets.paths import BUILD, FIRMWARE, INCLUDE

WORK = BUILD / "test" / "arduino"
LIBRARIES = WORK / "libraries"
SKETCH = arduino.EXAMPLES / "StepResponse"
#: The sketch of the general controller: gains in setup(), nothing generated.
GENERAL_SKETCH = arduino.EXAMPLES / "GeneralPID"
#: library.properties keys the 1.5 format requires (url aside: the project has no public page to name).
PROPERTIES = {"name", "version", "author", "maintainer", "sentence", "paragraph", "category", "architectures"}
CATEGORIES = {"Display", "Communication", "Signal Input/Output", "Sensors", "Device Control", "Timing",
              "Data Storage", "Data Processing", "Other"}
#: Every core cycle the sketch may take to reach main and then finish setup().
CYCLE_BUDGET = 20_000_000


@pytest.fixture(scope="module")
def library() -> Path:
    return arduino.package(LIBRARIES / arduino.NAME)


@pytest.fixture(scope="module")
def builder() -> None:
    """arduino-builder and Debian's core: a missing one fails the tests with the install command."""
    try:
        toolchain.require_arduino()
    except toolchain.ToolchainMissing as error:
        pytest.fail(str(error))


def properties(library: Path) -> dict[str, str]:
    lines = (library / "library.properties").read_text(encoding="utf-8").splitlines()
    return dict(line.split("=", 1) for line in lines if line and not line.startswith("#"))


def test_library_properties_are_the_1_5_format_with_the_package_version(library: Path) -> None:
    values = properties(library)
    assert PROPERTIES <= set(values)
    assert values["name"] == library.name == "avrpid"
    assert values["version"] == __version__ and re.fullmatch(r"\d+\.\d+\.\d+", __version__)
    assert values["category"] in CATEGORIES and values["architectures"] == "avr"
    assert (library / "src" / values["includes"]).is_file()


def test_src_holds_the_firmware_unchanged_and_nothing_arduino_would_compile_by_itself(library: Path) -> None:
    source = library / "src"
    copies = {arduino.RENAMED.get(path.name, path.name): path
              for path in [*INCLUDE.glob("*.h"), *(FIRMWARE / "src").iterdir()]}
    assert {"pid.c.inc", "pid_step_avr.S.inc", "pid.h", "pid_config_check.h", "pid_internal.h"} <= set(copies)
    for name, original in copies.items():
        assert (source / name).read_bytes() == original.read_bytes(), name
    own = {path.name for path in (FIRMWARE / "arduino").glob("*.h")}
    generated = {arduino.CONSTANTS_HEADER, arduino.GENERAL_HEADER}
    assert {path.name for path in source.iterdir()} == set(copies) | own | generated | set(arduino.GENERAL_SOURCES)
    # Arduino compiles only the general controller's two units, and links them only where a sketch uses them.
    compiled = {path.name for path in source.rglob("*") if path.suffix.lower() in (".c", ".cpp", ".s")}
    assert compiled == set(arduino.GENERAL_SOURCES)
    assert properties(library)["dot_a_linkage"] == "true"


def test_library_json_is_platformio_s_manifest_at_the_package_version(library: Path) -> None:
    manifest = json.loads((library / "library.json").read_text(encoding="utf-8"))
    assert manifest["name"] == "avrpid" and manifest["version"] == __version__
    assert manifest["frameworks"] == "arduino" and manifest["platforms"] == "atmelavr"
    assert (library / "src" / manifest["headers"]).is_file() and manifest["build"]["libArchive"] is True


def test_the_general_header_is_the_general_toml_s(library: Path, tmp_path: Path) -> None:
    cli.generate(arduino.GENERAL_CONFIG, tmp_path / "general.h")
    shipped = (library / "src" / arduino.GENERAL_HEADER).read_text(encoding="utf-8")
    assert shipped == (tmp_path / "general.h").read_text(encoding="utf-8")
    layout = header.read_layout(library / "src" / arduino.GENERAL_HEADER)
    assert not layout.fixed_scaling and layout.wide_integral and layout.derivative_filter
    assert layout.setpoint_weight_p == layout.setpoint_weight_d == "fraction"


def test_examples_are_the_sketches_without_a_generated_header(library: Path) -> None:
    for sketch in arduino.examples():
        shipped = library / "examples" / sketch.name
        assert sorted(path.name for path in shipped.iterdir()) == sorted(
            path.name for path in sketch.iterdir() if path.name != arduino.SKETCH_HEADER)
        assert (shipped / f"{sketch.name}.ino").is_file()
    assert (library / "examples" / SKETCH.name / arduino.SKETCH_CONFIG).is_file()
    # The general controller's sketch is the .ino alone.
    assert [path.name for path in (library / "examples" / GENERAL_SKETCH.name).iterdir()] == ["GeneralPID.ino"]


def test_the_constants_are_pid_h_s_own_lines_and_repeating_them_is_silent(library: Path, tmp_path: Path) -> None:
    constants = (library / "src" / arduino.CONSTANTS_HEADER).read_text(encoding="utf-8")
    pid_h = (INCLUDE / "pid.h").read_text(encoding="utf-8")
    defines = re.findall(r"^#define PID_\w+.*$|^#define AVRPID_VERSION\w*.*$", constants, re.MULTILINE)
    assert "#define PID_API_VERSION 3" in defines and "#define PID_FACTOR_MAX 32767" in defines
    assert all(line in pid_h.splitlines() for line in defines)
    # The sketch's order of includes, compiled strictly: pid.h's second definitions must not warn.
    cli.generate(SKETCH / arduino.SKETCH_CONFIG, tmp_path / arduino.SKETCH_HEADER)
    unit = tmp_path / "order.c"
    unit.write_text('#include <avrpid_constants.h>\n#include "pid_config.h"\n#include <avrpid.h>\n'
                    "int16_t step(pid_state_t *state) { return pid_step(state, 1, 0); }\n")
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-fsyntax-only", f"-I{library / 'src'}",
                    str(unit)], check=True)


def test_a_pid_h_with_more_than_defines_before_the_config_is_refused() -> None:
    pid_h = (INCLUDE / "pid.h").read_text(encoding="utf-8")
    changed = pid_h.replace(arduino.CONFIG_INCLUDE, "typedef int early_t;\n" + arduino.CONFIG_INCLUDE, 1)
    with pytest.raises(avrbuild.BuildError, match="early_t"):
        arduino.constants_header(changed)


def _portable_c(sketch: Path) -> None:
    """The documented way without the .S tab: PID_PORTABLE_C above the .c tab's includes."""
    (sketch.parent / "avrpid_kernel.S").unlink()
    unit = sketch.parent / "avrpid_implementation.c"
    unit.write_text("#define PID_PORTABLE_C\n" + unit.read_text(encoding="utf-8"), encoding="utf-8")


#: How the sketch gets pid_step(): as shipped (the .S tab's kernel), or the C step.
VARIANTS: dict[str, Callable[[Path], None] | None] = {"kernel": None, "portable-c": _portable_c}


class SketchBuild(NamedTuple):
    board: Board
    variant: str
    sketch: Path  # the copy's .ino, with its generated pid_config.h beside it
    elf: Path


@pytest.fixture(scope="module", params=[(board, variant) for board in arduino.BOARDS for variant in VARIANTS],
                ids=lambda case: f"{case[0].name}-{case[1]}")
def sketch_build(request: pytest.FixtureRequest, library: Path, builder: None) -> SketchBuild:
    board, variant = request.param
    name = f"{board.name}-{variant}"
    sketch = arduino.sketch_with_header(SKETCH, WORK / "sketches" / name / SKETCH.name)
    if change := VARIANTS[variant]:
        change(sketch)
    elf = arduino.compile_sketch(sketch, board, WORK / "builds" / name, [LIBRARIES], WORK / "cache")
    return SketchBuild(board, variant, sketch, elf)


def step_function(symbols: dict[str, avrbuild.Symbol]) -> str:
    """pid_step() of layout 0 as linked: the kernel's own name, or the C step under the name LTO gave it (the
    general controller's own name in its sketches)."""
    return next(name for name in sorted(symbols) if re.fullmatch(r"pid(_general)?_step_l0(\.\w+)*", name))


def test_the_sketch_compiles_with_its_kernel_choice_and_fits_the_board(sketch_build: SketchBuild) -> None:
    kernel = sketch_build.elf.parent / "sketch" / "avrpid_kernel.S.o"
    elf = avrbuild.symbols(sketch_build.elf)
    assert {"step_outputs", "step_busy"} <= set(elf)
    if sketch_build.variant == "kernel":
        assert "pid_step_l0" in avrbuild.symbols(kernel), "pid_step() must come from the sketch's .S tab"
        assert step_function(elf) == "pid_step_l0"
    else:
        assert not kernel.exists() and step_function(elf)
    sizes = avrbuild.section_sizes(sketch_build.elf)
    print(f"{sketch_build.board.fqbn} {sketch_build.variant}: {sizes.flash} bytes of flash, {sizes.ram} of RAM")
    # boards.txt's upload.maximum_size: the flash less the bootloader.
    assert sizes.flash <= {"atmega328p": 32_256, "atmega2560": 253_952}[sketch_build.board.mcu]


class SketchRun(NamedTuple):
    arrays: dict[str, list[int]]
    cycles: simavr.CallCycles


def run_sketch(elf: Path, mcu: str) -> SketchRun:
    """Run the sketch in simavr until setup() clears step_busy; its step_* arrays and pid_step's cycles."""
    module = simavr.driver()
    ffi, lib = module.ffi, module.lib
    symbols = avrbuild.symbols(elf)
    avr = lib.avrpid_sim_load(str(elf).encode(), mcu.encode(), 16_000_000)
    assert avr != ffi.NULL, f"libsimavr could not load {elf} as {mcu}"
    # step_busy is 1 from .data once the C runtime has run: from main on.
    assert lib.avrpid_sim_run_to(avr, symbols["main"].address, CYCLE_BUDGET) == lib.AVRPID_SIM_OK
    counts = ffi.new("avrpid_call_cycles_t *")
    status = lib.avrpid_sim_run_until_clear(avr, symbols["step_busy"].address, symbols[step_function(symbols)].address,
                                            CYCLE_BUDGET, counts, ffi.NULL)
    assert status == lib.AVRPID_SIM_OK, "setup() did not finish"
    arrays = {}
    for name in ("step_setpoints", "step_measurements", "step_outputs"):
        symbol = symbols[name]
        data = bytes(ffi.buffer(avr.data + symbol.address, symbol.size))
        arrays[name] = list(struct.unpack(f"<{symbol.size // 2}h", data))
    return SketchRun(arrays, simavr.CallCycles(int(counts.calls), int(counts.min), int(counts.max),
                                               int(counts.total)))


@pytest.mark.simavr
def test_the_sketch_on_target_equals_the_model(sketch_build: SketchBuild) -> None:
    config_header = sketch_build.sketch.parent / arduino.SKETCH_HEADER
    derived, _ = cli.derive(sketch_build.sketch.parent / arduino.SKETCH_CONFIG)
    layout = header.read_layout(config_header)
    assert derived[0].layout == layout and layout.runs_assembly_kernel
    run = run_sketch(sketch_build.elf, sketch_build.board.mcu)
    samples = list(zip(run.arrays["step_setpoints"], run.arrays["step_measurements"]))
    outputs = run.arrays["step_outputs"]
    assert outputs == model.run(layout, derived[0].params, samples)
    # Not a trivial sequence: both setpoints, both output limits and values between them.
    params = derived[0].params
    assert len({setpoint for setpoint, _ in samples}) == 2
    assert {params.output_min, params.output_max} < set(outputs) and len(set(outputs)) > 10
    assert run.cycles.calls == len(samples)
    print(f"{sketch_build.board.fqbn} {sketch_build.variant}: pid_step {run.cycles.minimum}..{run.cycles.maximum} "
          "cycles (the longest may hold millis()'s timer interrupt)")


def _without_header(sketch: Path) -> None:
    (sketch.parent / arduino.SKETCH_HEADER).unlink()


def _implementation_in_the_ino(sketch: Path) -> None:
    (sketch.parent / "avrpid_implementation.c").unlink()
    text = sketch.read_text(encoding="utf-8")
    sketch.write_text(text.replace("#include <avrpid.h>", "#include <avrpid_implementation.h>"), encoding="utf-8")


def _without_implementation(sketch: Path) -> None:
    (sketch.parent / "avrpid_implementation.c").unlink()


@pytest.mark.parametrize(("mistake", "message"), [
    (_without_header, "avrpid gen pid_config.toml -o pid_config.h"),
    (_implementation_in_the_ino, "avrpid_implementation_h_belongs_in_a_c_file_of_the_sketch"),
    # The library's general controller, compiled with a state of another layout, must not stand in for it.
    (_without_implementation, "undefined reference to `pid_init_l0'"),
], ids=["no-generated-header", "implementation-in-the-ino", "no-implementation-tab"])
def test_a_sketch_set_up_wrongly_fails_naming_the_fix(mistake: Callable[[Path], None], message: str,
                                                       library: Path, builder: None) -> None:
    name = mistake.__name__.strip("_")
    sketch = arduino.sketch_with_header(SKETCH, WORK / "sketches" / name / SKETCH.name)
    mistake(sketch)
    with pytest.raises(avrbuild.BuildError) as raised:
        arduino.compile_sketch(sketch, arduino.BOARDS[0], WORK / "builds" / name, [LIBRARIES], WORK / "cache")
    assert message in str(raised.value)


def test_invoke_arduino_writes_the_release_zip_with_the_folder_at_its_root(tmp_path: Path) -> None:
    import zipfile

    output = tmp_path / "libraries" / "avrpid"
    tasks.arduino(Context(), output=str(output), zip_file=True)
    archive = output.parent / f"avrpid-{__version__}.zip"
    names = zipfile.ZipFile(archive).namelist()
    assert {"avrpid/library.properties", "avrpid/library.json", "avrpid/src/avrpid.h",
            f"avrpid/src/{arduino.GENERAL_HEADER}", "avrpid/examples/GeneralPID/GeneralPID.ino"} <= set(names)


def test_invoke_arduino_writes_the_library(tmp_path: Path) -> None:
    output = tmp_path / "libraries" / "avrpid"
    tasks.arduino(Context(), output=str(output))
    assert properties(output)["version"] == __version__ and (output / "src" / "avrpid_implementation.h").is_file()


def test_invoke_arduino_without_arduino_builder_exits_2_with_the_install_command(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(shutil, "which", lambda program: None)
    with pytest.raises(Exit) as raised:
        tasks.arduino(Context(), output=str(tmp_path / "libraries" / "avrpid"), compile_examples=True)
    assert raised.value.code == 2 and toolchain.ARDUINO_APT_COMMAND in str(raised.value.message)


@pytest.fixture(scope="module", params=arduino.BOARDS, ids=lambda board: board.name)
def general_build(request: pytest.FixtureRequest, library: Path, builder: None) -> tuple[Board, Path]:
    board = request.param
    sketch = WORK / "sketches" / f"general-{board.name}" / GENERAL_SKETCH.name
    if sketch.exists():
        shutil.rmtree(sketch)
    shutil.copytree(GENERAL_SKETCH, sketch)
    elf = arduino.compile_sketch(sketch / f"{GENERAL_SKETCH.name}.ino", board,
                                 WORK / "builds" / f"general-{board.name}", [LIBRARIES], WORK / "cache")
    return board, elf


def sketch_gains(text: str) -> tuple[gains_to_params.PhysicalGains, float]:
    """The gains GeneralPID.ino sets in setup(), and the Kp it changes to on the running loop."""
    values = {name: float(value) for name, value in re.findall(r"^  gains\.(\w+) = (-?[\d.]+)f?;", text, re.MULTILINE)}
    changed = float(re.findall(r"^        gains\.kp = ([\d.]+)f;", text, re.MULTILINE)[0])
    single = {name: float(np.float32(value)) if "output" not in name else int(value) for name, value in values.items()}
    return gains_to_params.PhysicalGains(**single), float(np.float32(changed))


@pytest.mark.simavr
def test_the_general_sketch_sets_its_gains_on_the_board_and_equals_the_model(
        general_build: tuple[Board, Path], library: Path) -> None:
    board, elf = general_build
    layout = header.read_layout(library / "src" / arduino.GENERAL_HEADER)
    gains, kp = sketch_gains((GENERAL_SKETCH / f"{GENERAL_SKETCH.name}.ino").read_text(encoding="utf-8"))
    first = gains_to_params.params_from_gains(gains, layout)
    second = gains_to_params.params_from_gains(replace(gains, kp=kp), layout)
    assert first.scaling != second.scaling  # the change of Kp moves the scaling: run-time data
    run = run_sketch(elf, board.mcu)
    samples = list(zip(run.arrays["step_setpoints"], run.arrays["step_measurements"]))
    controller = model.Pid(layout, first)
    expected = []
    for index, (setpoint, measurement) in enumerate(samples):
        if index == len(samples) // 4:
            controller.set_params(second)
        expected.append(controller.step(setpoint, measurement))
    assert run.arrays["step_outputs"] == expected
    assert len(set(expected)) > 10 and first.output_max in expected
    sizes = avrbuild.section_sizes(elf)
    print(f"{board.fqbn} general controller: {sizes.flash} bytes of flash, {sizes.ram} of RAM; pid_step "
          f"{run.cycles.minimum}..{run.cycles.maximum} cycles")


def test_a_sketch_with_its_own_header_links_nothing_of_the_general_controller(sketch_build: SketchBuild) -> None:
    # The library's archive was built, and none of it was pulled in: the sketch defines its own controller,
    # and calls no pid_params_from_gains(), so that is not linked either.
    assert (sketch_build.elf.parent / "libraries" / "avrpid" / "avrpid.a").is_file()
    linked = set(avrbuild.symbols(sketch_build.elf))
    assert not {"params_from_gains_any_layout", "pid_params_from_gains_l0"} & linked
