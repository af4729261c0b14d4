"""Where the firmware sources and the build outputs live.

The builds and simulators compile firmware/ from a checkout of the repository: the one this package
was installed from in development mode (``pip install -e .``), or the one ``AVRPID_ROOT`` names. The
header generator (avrpid.gen) needs none of this.
"""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(os.environ.get("AVRPID_ROOT") or Path(__file__).resolve().parents[3])
FIRMWARE = REPO / "firmware"
INCLUDE = FIRMWARE / "include"
#: What a host build compiles; AVR builds add the assembly kernel, which guards itself by MUL.
GAINS_SOURCE = FIRMWARE / "src" / "pid_gains.c"
LIBRARY_SOURCES = (FIRMWARE / "src" / "pid.c", GAINS_SOURCE)
AVR_LIBRARY_SOURCES = (*LIBRARY_SOURCES, FIRMWARE / "src" / "pid_step_avr.S")
#: The relay autotuner, which a firmware compiles beside the library where it tunes on the device.
AUTOTUNE_SOURCE = FIRMWARE / "src" / "pid_autotune.c"


def library_files() -> list[Path]:
    """Every file a library build reads: pid.c includes its .inc bodies and headers, so a cached build is
    stale when any of them changes."""
    return sorted([*(FIRMWARE / "src").iterdir(), *INCLUDE.iterdir()])


DEFAULT_CONFIG = FIRMWARE / "config" / "default.toml"
BUILD = REPO / "build"
REPORTS = BUILD / "reports"
