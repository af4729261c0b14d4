"""Shared fixtures: generated headers, host builds of pid.c, and simavr runners, per layout."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from avrpid.gen import header
from avrpid.targets import avrbuild, host, simavr
from avrpid.targets.paths import DEFAULT_CONFIG
from support import (
    LAYOUT_CONFIGS,
    LAYOUT_TARGETS,
    PROFILE,
    REQUIRED_LAYOUT_STEPS,
    REQUIRED_RANDOM_STEPS,
    SCALING_LABEL,
    HostBuild,
    generated_header,
    random_steps,
    required_steps,
)

#: Fixtures that run code in simavr: a test that uses one is a simavr test, whatever its module says.
SIMAVR_FIXTURES = {"vector_runner", "layout_runner"}

def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if SIMAVR_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.simavr)


def pytest_report_header() -> str:
    return f"avrpid test profile: {PROFILE}"


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    # The requirement is a count of steps actually checked, so a silently shrunken run fails.
    if PROFILE == "full" and exitstatus == 0:
        short = {build: count for build, count in random_steps.items() if count < required_steps(build)}
        if short:
            print(f"\nrandom steps below the required {REQUIRED_RANDOM_STEPS} (example) or "
                  f"{REQUIRED_LAYOUT_STEPS} (other layouts): {short}")
            session.exitstatus = 1


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if random_steps:
        named = {build: count for build, count in random_steps.items() if SCALING_LABEL not in build}
        scalings: dict[str, list[int]] = {}
        for build, count in random_steps.items():
            if SCALING_LABEL in build:
                scalings.setdefault(build.split(f"-{SCALING_LABEL}")[0], []).append(count)
        terminalreporter.write_line("random steps checked against avrpid.model: " + ", ".join(
            [f"{build} {count}" for build, count in sorted(named.items())] +
            [f"{build} {len(counts)} forced scalings, >= {min(counts)} each"
             for build, counts in sorted(scalings.items())]))


@pytest.fixture(scope="session")
def example_header() -> Path:
    """pid_config.h generated from the shipped example configuration."""
    return generated_header("default", DEFAULT_CONFIG)


@pytest.fixture(scope="session")
def avr221_header() -> Path:
    """A layout with AVR221's own scaling (factors x 128, integral in 1/128 counts), for hand-worked values."""
    return generated_header("full_range", LAYOUT_CONFIGS["full_range"])


@pytest.fixture(scope="session", params=host.VARIANTS)
def host_build(request: pytest.FixtureRequest, example_header: Path) -> HostBuild:
    """pid.c compiled for the host, plainly and with gcc's and clang's UBSan (any undefined behaviour aborts)."""
    return HostBuild(f"host-{request.param}", host.build(example_header, request.param),
                     header.read_layout(example_header), example_header)


@pytest.fixture(scope="session")
def avr221_build(avr221_header: Path) -> HostBuild:
    return HostBuild("host-avr221", host.build(avr221_header, "ubsan"), header.read_layout(avr221_header),
                     avr221_header)


@pytest.fixture(scope="session", ids=lambda case: f"{case[0]}-{case[1]}",
                params=[(name, variant) for name in LAYOUT_CONFIGS for variant in host.VARIANTS])
def layout_build(request: pytest.FixtureRequest) -> HostBuild:
    """pid.c on the host in each extra layout, plainly and with UBSan."""
    name, variant = request.param
    config_header = generated_header(name, LAYOUT_CONFIGS[name])
    return HostBuild(f"host-{variant}-{name}", host.build(config_header, variant), header.read_layout(config_header),
                     config_header)


@pytest.fixture(scope="session", params=avrbuild.REPORT_TARGETS, ids=lambda target: target.slug)
def vector_runner(request: pytest.FixtureRequest, example_header: Path) -> Iterator[simavr.VectorRunner]:
    """pid.c on a simulated AVR core, one per report target, in the example's layout."""
    yield simavr.VectorRunner(request.param, example_header)


@pytest.fixture(scope="session", params=[(name, target) for name in LAYOUT_CONFIGS for target in LAYOUT_TARGETS],
                ids=lambda case: f"{case[0]}-{case[1].slug}")
def layout_runner(request: pytest.FixtureRequest) -> Iterator[simavr.VectorRunner]:
    """pid.c on simulated cores in each extra layout."""
    name, target = request.param
    yield simavr.VectorRunner(target, generated_header(name, LAYOUT_CONFIGS[name]))
