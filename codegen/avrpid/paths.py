"""Where the repository's firmware sources and build outputs live.

The build and simulation helpers work on a checkout (``pip install -e .``):
they compile firmware/ from the tree this package sits in.
"""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FIRMWARE = REPO / "firmware"
INCLUDE = FIRMWARE / "include"
#: What a host build compiles; AVR builds add the assembly kernel, which guards itself by MUL.
LIBRARY_SOURCES = (FIRMWARE / "src" / "pid.c",)
AVR_LIBRARY_SOURCES = (*LIBRARY_SOURCES, FIRMWARE / "src" / "pid_step_avr.S")
DEFAULT_CONFIG = FIRMWARE / "config" / "default.toml"
BUILD = REPO / "build"
REPORTS = BUILD / "reports"
