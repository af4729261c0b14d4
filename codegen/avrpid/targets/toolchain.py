"""Detect the Debian AVR toolchain and say exactly how to install it."""

from __future__ import annotations

import shutil
from pathlib import Path

#: The AVR toolchain and libsimavr: what every firmware build and simulation needs, and require() checks.
AVR_PACKAGES = ("gcc-avr", "avr-libc", "binutils-avr", "simavr", "libsimavr-dev")
APT_COMMAND = f"apt-get update && apt-get install -y {' '.join(AVR_PACKAGES)}"
#: Offline Arduino builds (`invoke arduino`, the Arduino library's tests); require_arduino() checks them.
ARDUINO_PACKAGES = ("arduino-builder", "arduino-core-avr")
ARDUINO_APT_COMMAND = f"apt-get update && apt-get install -y {' '.join(ARDUINO_PACKAGES)}"
#: clang and its sanitizer runtime: the host tests build pid.c under clang's UBSan beside gcc's.
HOST_PACKAGES = ("clang", "libclang-rt-14-dev")
#: Frama-C and its Eva plug-in: `invoke prove`; require_frama_c() checks it.
PROOF_PACKAGES = ("frama-c-base",)
PROOF_APT_COMMAND = f"apt-get update && apt-get install -y {' '.join(PROOF_PACKAGES)}"
#: The build packages `invoke setup` installs: the AVR toolchain, the Arduino builder and core, clang and
#: Frama-C.
PACKAGES = AVR_PACKAGES + ARDUINO_PACKAGES + HOST_PACKAGES + PROOF_PACKAGES
#: Only the report's browser test needs these; `invoke setup` installs them with the toolchain.
BROWSER_PACKAGES = ("chromium",)
SETUP_COMMAND = ("apt-get update && apt-get install -y "
                 f"{' '.join(AVR_PACKAGES + BROWSER_PACKAGES + ARDUINO_PACKAGES + HOST_PACKAGES + PROOF_PACKAGES)}")

#: What each package provides that avrpid uses: a program on PATH or a file.
_EVIDENCE = {
    "gcc-avr": "avr-gcc",
    "binutils-avr": "avr-size",
    "avr-libc": "/usr/lib/avr/include/avr/io.h",
    "simavr": "simavr",
    "libsimavr-dev": "/usr/include/simavr/sim_avr.h",
    "chromium": "chromium",
    "arduino-builder": "arduino-builder",
    "arduino-core-avr": "/usr/share/arduino/hardware/arduino/avr/platform.txt",
    "clang": "clang",
    "frama-c-base": "frama-c",
    "libclang-rt-14-dev": "/usr/lib/llvm-14/lib/clang/14.0.6/lib/linux/libclang_rt.ubsan_standalone-x86_64.so",
}


class ToolchainMissing(RuntimeError):
    pass


def missing_packages(packages: tuple[str, ...] = AVR_PACKAGES) -> list[str]:
    """Those of ``packages`` (Debian names) whose programs or files are not present."""
    def present(evidence: str) -> bool:
        return Path(evidence).exists() if evidence.startswith("/") else shutil.which(evidence) is not None

    return [package for package in packages if not present(_EVIDENCE[package])]


def require() -> None:
    """Raise ToolchainMissing, naming the packages and the install command, if any is absent."""
    missing = missing_packages()
    if missing:
        raise ToolchainMissing(
            f"the AVR toolchain is incomplete (missing: {' '.join(missing)}). "
            f"Run `invoke setup` as root, or: sudo sh -c '{APT_COMMAND}'"
        )


def require_arduino() -> None:
    """Raise ToolchainMissing, naming the packages and the install command, unless arduino-builder and
    Debian's Arduino AVR core are present."""
    missing = missing_packages(ARDUINO_PACKAGES)
    if missing:
        raise ToolchainMissing(
            f"the Arduino build tools are missing ({' '.join(missing)}). "
            f"Run `invoke setup` as root, or: sudo sh -c '{ARDUINO_APT_COMMAND}'"
        )


def require_frama_c() -> None:
    """Raise ToolchainMissing, with the install command, unless Frama-C is present."""
    if missing_packages(PROOF_PACKAGES):
        raise ToolchainMissing(f"Frama-C is missing (Debian's frama-c-base). Run `invoke setup` as root, or: "
                               f"sudo sh -c '{PROOF_APT_COMMAND}'")
