"""library.json: the PlatformIO manifest compiles exactly pid.c, pid_gains.c and pid_step_avr.S, and exports pid.h's
folder."""

from __future__ import annotations

import glob
import json
import os
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest

from avrpid import __version__
from avrpid.gen import cli
from avrpid.targets import toolchain
from avrpid.targets.paths import FIRMWARE, INCLUDE, REPO

MANIFEST = REPO / "library.json"
#: The extensions PlatformIO builds as sources; everything else in srcDir is only ever included.
PLATFORMIO_SOURCE_EXTENSIONS = ("c", "cc", "cpp", "cxx", "c++", "S", "spp", "SPP", "sx", "s", "asm", "ASM")


@pytest.fixture(scope="module")
def manifest() -> dict[str, Any]:
    return json.loads(MANIFEST.read_text(encoding="utf-8"))


def platformio_sources(source_dir: Path, source_filter: str | list[str]) -> set[str]:
    """What PlatformIO's source filter selects: each +<glob> adds and each -<glob> removes, in order, the
    source files it matches (a matched folder stands for every file under it), relative to srcDir."""
    text = " ".join(source_filter) if isinstance(source_filter, list) else source_filter
    selected: set[str] = set()
    for action, pattern in re.findall(r"([+-])<([^>]+)>", text):
        matched: set[str] = set()
        for item in glob.glob(os.path.join(glob.escape(str(source_dir)), pattern), recursive=True):
            files = ([os.path.join(root, name) for root, _, names in os.walk(item) for name in names]
                     if os.path.isdir(item) else [item])
            matched |= {os.path.relpath(path, source_dir) for path in files
                        if path.rsplit(".", 1)[-1] in PLATFORMIO_SOURCE_EXTENSIONS}
        selected = selected | matched if action == "+" else selected - matched
    return selected


def test_the_manifest_names_the_library_at_the_package_version(manifest: dict[str, Any]) -> None:
    assert manifest["name"] == "avrpid" and manifest["version"] == __version__
    assert (REPO / manifest["build"]["includeDir"] / manifest["headers"]).is_file()


def test_source_and_include_folders_are_the_firmware_s(manifest: dict[str, Any]) -> None:
    build = manifest["build"]
    assert (REPO / build["srcDir"]).resolve() == (FIRMWARE / "src").resolve()
    assert (REPO / build["includeDir"]).resolve() == INCLUDE.resolve()
    assert "flags" not in build  # pid_config.h's folder comes from the project's build_flags


def test_the_filter_selects_exactly_the_library_s_units(manifest: dict[str, Any]) -> None:
    build = manifest["build"]
    assert platformio_sources(REPO / build["srcDir"], build["srcFilter"]) == {"pid.c", "pid_gains.c", "pid_autotune.c",
                                                                              "pid_step_avr.S"}
    # Without the filter PlatformIO would build every source of the folder: the filter is what narrows it.
    assert platformio_sources(REPO / build["srcDir"], "+<*>") >= {"pid.c", "pid_step_avr.S"}


def _quoted_includes(path: Path) -> set[str]:
    return set(re.findall(r'^\s*#\s*include\s+"([^"]+)"', path.read_text(encoding="utf-8"), re.MULTILINE))


def test_every_quoted_include_is_found_in_the_two_folders_but_the_project_s_header(manifest: dict[str, Any]) -> None:
    build = manifest["build"]
    folders = [REPO / build["srcDir"], REPO / build["includeDir"]]
    pending = [REPO / build["srcDir"] / name for name in platformio_sources(folders[0], build["srcFilter"])]
    seen: set[Path] = set()
    missing: set[str] = set()
    while pending:
        path = pending.pop()
        if path in seen:
            continue
        seen.add(path)
        for name in _quoted_includes(path):
            found = [folder / name for folder in (path.parent, *folders) if (folder / name).is_file()]
            if found:
                pending.append(found[0])
            else:
                missing.add(name)
    assert missing == {"pid_config.h"}
    assert {path.name for path in seen} >= {"pid.h", "pid_config_check.h", "pid_internal.h", "pid_kernel_avr.inc"}


def test_the_exported_files_exist(manifest: dict[str, Any]) -> None:
    exported = manifest["export"]["include"]
    assert all((REPO / path).exists() for path in exported)
    assert {manifest["build"]["srcDir"], manifest["build"]["includeDir"], "library.json"} <= set(exported)


def test_what_the_manifest_selects_links_into_a_program(manifest: dict[str, Any], tmp_path: Path) -> None:
    """PlatformIO's build of the library with the project's -I for pid_config.h, by avr-gcc by hand."""
    toolchain.require()
    build = manifest["build"]
    cli.generate(FIRMWARE / "config" / "default.toml", tmp_path / "pid_config.h")
    main = tmp_path / "main.c"
    main.write_text('#include "pid.h"\nstatic pid_state_t state;\nstatic const pid_params_t params = PID_PARAMS_INIT;\n'
                    "int main(void) { pid_init(&state, &params); return pid_step(&state, 1, 0); }\n")
    sources = [REPO / build["srcDir"] / name for name in sorted(platformio_sources(REPO / build["srcDir"],
                                                                                  build["srcFilter"]))]
    subprocess.run(["avr-gcc", "-mmcu=atmega328p", "-Os", "-std=c99", "-Wall", "-Wextra", "-Werror",
                    f"-I{REPO / build['includeDir']}", f"-I{tmp_path}", str(main), *map(str, sources),
                    "-o", str(tmp_path / "program.elf")], check=True)
    symbols = subprocess.run(["avr-nm", str(tmp_path / "program.elf")], capture_output=True, text=True,
                             check=True).stdout
    assert re.search(r" T pid_step_l0$", symbols, re.MULTILINE)
