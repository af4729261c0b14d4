"""The Arduino library: packaged from firmware/ at build time, and sketches compiled with arduino-builder.

Arduino compiles a library's src/ without the sketch folder on the include path, so a library that
compiled pid.c itself could never see a sketch's own pid_config.h. This library compiles nothing by
itself: it ships headers only, and the sketch compiles the implementation in one .c tab
(<avrpid_implementation.h>, pid.c as a header) and the assembly kernel in one .S tab
(<avrpid_kernel.h>, pid_step_avr.S as a header), each after its own pid_config.h. pid.h still includes
"pid_config.h" by name: the library's stand-in (firmware/arduino/pid_config.h) is what it finds, and
it only checks that the sketch's header came first. That header checks itself against pid.h's
constants, so those come first of all, from <avrpid_constants.h>: pid.h's lines before its
``#include "pid_config.h"``, copied at build time.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from avrpid import __version__
from avrpid.gen import cli
from avrpid.targets import toolchain
from avrpid.targets.avrbuild import BuildError
from avrpid.targets.paths import BUILD, FIRMWARE, INCLUDE, REPO

NAME = "avrpid"
#: The library's own files (library.properties template, the header-only units, keywords.txt).
LIBRARY_FILES = FIRMWARE / "arduino"
#: Example sketches, one folder each, with their pid_config.toml.
EXAMPLES = REPO / "examples" / "arduino"
OUTPUT = BUILD / "arduino" / NAME
#: The firmware files copied under another name, so that Arduino, which compiles every .c, .cpp and .S
#: of a library, compiles them only where the sketch includes them.
RENAMED = {"pid.c": "pid.c.inc", "pid_gains.c": "pid_gains.c.inc", "pid_autotune.c": "pid_autotune.c.inc",
           "pid_step_avr.S": "pid_step_avr.S.inc"}
#: The general controller's configuration, and the header the package generates from it into src/.
GENERAL_CONFIG = LIBRARY_FILES / "general.toml"
GENERAL_HEADER = "avrpid_general_config.h"
#: The units Arduino compiles with the library: the general controller's, linked only where a sketch uses it.
GENERAL_SOURCES = ("avrpid_general.c", "avrpid_general_gains.c")
CONSTANTS_HEADER = "avrpid_constants.h"
CONFIG_INCLUDE = '#include "pid_config.h"'
#: What the sketch's TOML is called and the header generated beside it.
SKETCH_CONFIG = "pid_config.toml"
SKETCH_HEADER = "pid_config.h"


@dataclass(frozen=True)
class Board:
    name: str
    fqbn: str
    mcu: str  # avr-gcc's and simavr's name for its part


BOARDS = (Board("uno", "arduino:avr:uno", "atmega328p"),
          Board("mega", "arduino:avr:mega:cpu=atmega2560", "atmega2560"))

HARDWARE = Path("/usr/share/arduino/hardware")
TOOLS = Path("/usr/bin")
#: The Debian core's build settings that arduino-builder cannot find by itself: ctags (the core has no
#: pattern of its own), avr-gcc on PATH, and DECIMAL_DIG, which the 1.8.7 core needs and avr-gcc 5.4 lacks.
PREFERENCES = (
    "tools.ctags.path=/usr/bin",
    "tools.ctags.cmd.path={path}/arduino-ctags",
    'tools.ctags.pattern="{cmd.path}" -u --language-force=c++ -f - --c++-kinds=svpf --fields=KSTtzns '
    '--line-directives "{source_file}"',
    "compiler.path=/usr/bin/",
    "compiler.cpp.extra_flags=-DDECIMAL_DIG=17",
)


def constants_header(pid_h: str) -> str:
    """<avrpid_constants.h>: the #defines pid.h makes before it includes pid_config.h.

    pid.h repeats them word for word afterwards, which C allows. Anything else there is an error, so a
    change of pid.h cannot slip past the packaging.
    """
    guard = "#define AVRPID_PID_H\n"
    start, end = pid_h.find(guard), pid_h.find(CONFIG_INCLUDE)
    if start < 0 or end < start:
        raise BuildError(f"pid.h: expected {guard.strip()} and then {CONFIG_INCLUDE}")
    body = pid_h[start + len(guard):end]
    code = re.sub(r"/\*.*?\*/", "", body, flags=re.DOTALL)
    stray = [line for line in code.replace("\\\n", " ").splitlines()
             if line.strip() and not line.lstrip().startswith("#define ")]
    if stray:
        raise BuildError(f"pid.h: only #defines may come before {CONFIG_INCLUDE}, not: {stray[0].strip()}")
    return ("/*\n * avrpid_constants.h: pid.h's constants, which the sketch's pid_config.h checks itself against.\n"
            " * Include it first, then \"pid_config.h\", then <avrpid.h>. Copied from pid.h by the library's build.\n"
            " */\n#ifndef AVRPID_CONSTANTS_H\n#define AVRPID_CONSTANTS_H\n" + body.rstrip() + "\n\n"
            "#endif /* AVRPID_CONSTANTS_H */\n")


def package(output: Path = OUTPUT) -> Path:
    """Write the Arduino library (1.5 format) to ``output``, replacing what was there; returns ``output``.

    Arduino finds libraries as the folders of a libraries folder: give arduino-builder ``output``'s
    parent, and keep nothing else there.

    library.properties and library.json with avrpid's version; src/ with pid.h, the check header, the
    internal header and bodies, pid.c, pid_gains.c and pid_step_avr.S renamed, the header-only units, the
    constants, and the general controller (its generated header and the two units that compile it);
    examples/ with each sketch (and its TOML where it has one; no generated header: each user generates
    their own).
    """
    if output.exists():
        shutil.rmtree(output)
    source = output / "src"
    source.mkdir(parents=True)
    properties = (LIBRARY_FILES / "library.properties").read_text(encoding="utf-8")
    (output / "library.properties").write_text(properties.replace("@VERSION@", __version__), encoding="utf-8")
    manifest = (LIBRARY_FILES / "library.json").read_text(encoding="utf-8")
    (output / "library.json").write_text(manifest.replace("@VERSION@", __version__), encoding="utf-8")
    for name in GENERAL_SOURCES:
        shutil.copy2(LIBRARY_FILES / name, source / name)
    cli.generate(GENERAL_CONFIG, source / GENERAL_HEADER)
    shutil.copy2(LIBRARY_FILES / "keywords.txt", output / "keywords.txt")
    for path in sorted(LIBRARY_FILES.glob("*.h")):
        shutil.copy2(path, source / path.name)
    for path in sorted([*INCLUDE.glob("*.h"), *(FIRMWARE / "src").iterdir()]):
        shutil.copy2(path, source / RENAMED.get(path.name, path.name))
    (source / CONSTANTS_HEADER).write_text(constants_header((INCLUDE / "pid.h").read_text(encoding="utf-8")),
                                           encoding="utf-8")
    for sketch in sorted(path for path in EXAMPLES.iterdir() if path.is_dir()):
        shutil.copytree(sketch, output / "examples" / sketch.name, ignore=shutil.ignore_patterns(SKETCH_HEADER))
    return output


def release_zip(library: Path) -> Path:
    """The library folder as the zip that Arduino's "Add .ZIP Library" and the Library Manager take (the
    folder itself at its root), beside it as avrpid-VERSION.zip; returns its path."""
    archive = library.parent / f"{NAME}-{__version__}"
    return Path(shutil.make_archive(str(archive), "zip", root_dir=library.parent, base_dir=library.name))


def examples() -> list[Path]:
    """The example sketch folders."""
    return sorted(path for path in EXAMPLES.iterdir() if path.is_dir())


def sketch_with_header(sketch: Path, destination: Path) -> Path:
    """A copy of the sketch folder ``sketch`` at ``destination`` (replaced), with its pid_config.h
    generated from its pid_config.toml by avrpid gen where it has one (the general controller's sketches
    have none); returns the copy's .ino."""
    if destination.exists():
        shutil.rmtree(destination)
    shutil.copytree(sketch, destination, ignore=shutil.ignore_patterns(SKETCH_HEADER))
    if not (destination / SKETCH_CONFIG).exists():
        return destination / f"{sketch.name}.ino"
    status = cli.main(["gen", str(destination / SKETCH_CONFIG), "-o", str(destination / SKETCH_HEADER)])
    if status:
        raise BuildError(f"avrpid gen {destination / SKETCH_CONFIG} failed (exit {status})")
    return destination / f"{sketch.name}.ino"


def builder_command(sketch: Path, build_path: Path, board: Board, libraries: Sequence[Path] = (),
                    cache: Path | None = None) -> list[str]:
    """The arduino-builder command line that compiles ``sketch`` (its .ino) for ``board`` on Debian's core."""
    return ["arduino-builder", "-compile", "-hardware", str(HARDWARE), "-tools", str(TOOLS),
            "-fqbn", board.fqbn, "-build-path", str(build_path),
            *(["-build-cache", str(cache)] if cache else []),
            *(f"-prefs={preference}" for preference in PREFERENCES),
            *(argument for library in libraries for argument in ("-libraries", str(library))),
            str(sketch)]


def compile_sketch(sketch: Path, board: Board, build_path: Path, libraries: Sequence[Path] = (OUTPUT.parent,),
                   cache: Path | None = None) -> Path:
    """Compile ``sketch`` (its .ino) for ``board`` in ``build_path`` (emptied first); returns the ELF.

    ``libraries`` are folders that hold libraries, as Arduino's sketchbook/libraries does.
    """
    toolchain.require_arduino()
    # arduino-builder needs absolute paths: it cannot relate a relative build path to its own outputs.
    sketch, build_path = sketch.resolve(), build_path.resolve()
    libraries = [library.resolve() for library in libraries]
    cache = cache.resolve() if cache else None
    if build_path.exists():
        shutil.rmtree(build_path)
    build_path.mkdir(parents=True)
    if cache:
        cache.mkdir(parents=True, exist_ok=True)
    command = builder_command(sketch, build_path, board, libraries, cache)
    result = subprocess.run(command, capture_output=True, text=True, check=False)
    elf = build_path / f"{sketch.name}.elf"
    if result.returncode != 0 or not elf.exists():
        raise BuildError(f"{' '.join(command)}\n{(result.stdout + result.stderr).strip()}")
    return elf
