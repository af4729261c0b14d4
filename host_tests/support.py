"""Helpers the tests share: the test profile, random-step accounting, and host builds per layout."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path
from types import ModuleType
from typing import NamedTuple

from avrpid.gen import cli, header
from avrpid.model import Layout
from avrpid.targets import host
from avrpid.targets.avrbuild import Target
from avrpid.targets.paths import BUILD

#: "full" is what CI runs; "quick" (invoke test --quick) is for editing sessions.
PROFILE = os.environ.get("AVRPID_TEST_PROFILE", "full")
#: Random controller steps each build must be checked on in the full profile: the example's layout
#: (what the budgets are measured on) gets the most; every other layout at least the second figure.
REQUIRED_RANDOM_STEPS = 100_000
REQUIRED_LAYOUT_STEPS = 10_000

random_steps: Counter[str] = Counter()


#: Marks the random-step counts of test_scalings.py's layouts, which are set in the header directly.
SCALING_LABEL = "scaling-"
#: Marks those of test_mixed.py's firmwares with several controllers, each an extra layout's run.
MIXED_LABEL = "-mixed-"


def required_steps(build: str) -> int:
    other_layout = (SCALING_LABEL in build or MIXED_LABEL in build
                    or any(build.endswith(f"-{name}") for name in LAYOUT_CONFIGS))
    return REQUIRED_LAYOUT_STEPS if other_layout else REQUIRED_RANDOM_STEPS


class HostBuild(NamedTuple):
    name: str
    module: ModuleType
    layout: Layout
    config_header: Path


#: Configurations whose layouts (scaling and features) the bit-exactness tests cover besides the
#: shipped example: every feature, both directions, each scaling shape.
LAYOUT_CONFIGS = {path.stem: path for path in sorted((Path(__file__).parent / "configs").glob("*.toml"))}
#: Where each extra layout runs in simavr: the shipped path and the portable C, on the 328P and on a core without MUL.
LAYOUT_TARGETS = (Target("atmega328p", "-Os"), Target("atmega328p", "-Os", portable_c=True),
                  Target("attiny85", "-Os"), Target("attiny85", "-Os", portable_c=True))


def generated_header(name: str, config: Path) -> Path:
    output = BUILD / "test" / name / "pid_config.h"
    output.parent.mkdir(parents=True, exist_ok=True)
    # Layout configurations test arithmetic shapes, one of them with a deliberately coarse I factor.
    cli.generate(config, output, allow_coarse=True)
    return output


def build_for(name: str, toml_text: str, variant: host.Variant = "plain") -> HostBuild:
    """pid.c on the host in the layout that the configuration ``toml_text`` generates."""
    source = BUILD / "test" / "configs" / name / "config.toml"
    source.parent.mkdir(parents=True, exist_ok=True)
    if not source.exists() or source.read_text() != toml_text:
        source.write_text(toml_text)
    config_header = generated_header(f"configs/{name}", source)
    return HostBuild(f"host-{variant}-{name}", host.build(config_header, variant), header.read_layout(config_header),
                     config_header)


def mnemonics(code: list[str]) -> set[str]:
    """The instructions' mnemonics, from avrbuild.instructions' text."""
    return {line.split()[0] for line in code}


def calls(code: list[str]) -> bool:
    """Whether the code calls a function (libgcc's multiply helpers, in a C step)."""
    return any(mnemonic.endswith("call") for mnemonic in mnemonics(code))
