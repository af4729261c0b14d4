"""Shared fixtures: the generated example header, host builds of pid.c, and simavr runners."""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import NamedTuple

import pytest

from avrpid import avrbuild, cli, host, simavr
from avrpid.paths import BUILD, DEFAULT_CONFIG

#: "full" is what CI runs; "quick" (invoke test --quick) is for editing sessions.
PROFILE = os.environ.get("AVRPID_TEST_PROFILE", "full")
#: Random controller steps each property test must reach per build in the full profile.
REQUIRED_RANDOM_STEPS = 100_000

random_steps: Counter[str] = Counter()


def pytest_report_header() -> str:
    return f"avrpid test profile: {PROFILE}"


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    # The requirement is a count of steps actually checked, so a silently shrunken run fails.
    if PROFILE == "full" and exitstatus == 0:
        short = {build: count for build, count in random_steps.items() if count < REQUIRED_RANDOM_STEPS}
        if short:
            print(f"\nrandom steps below {REQUIRED_RANDOM_STEPS}: {short}")
            session.exitstatus = 1


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if random_steps:
        terminalreporter.write_line("random steps checked against avrpid.model: " + ", ".join(
            f"{build} {count}" for build, count in sorted(random_steps.items())))


@pytest.fixture(scope="session")
def example_header() -> Path:
    """pid_config.h generated from the shipped example configuration."""
    output = BUILD / "test" / "pid_config.h"
    cli.generate(DEFAULT_CONFIG, output)
    return output


class HostBuild(NamedTuple):
    name: str
    module: ModuleType


@pytest.fixture(scope="session", params=["plain", "ubsan"])
def host_build(request: pytest.FixtureRequest, example_header: Path) -> HostBuild:
    """pid.c compiled for the host, plainly and with UBSan (any undefined behaviour aborts)."""
    return HostBuild(f"host-{request.param}", host.build(example_header, request.param))


@pytest.fixture(scope="session", params=avrbuild.REPORT_TARGETS, ids=lambda target: target.slug)
def vector_runner(request: pytest.FixtureRequest) -> Iterator[simavr.VectorRunner]:
    """pid.c on a simulated AVR core, one per report target."""
    yield simavr.VectorRunner(request.param)
