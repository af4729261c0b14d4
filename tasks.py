"""Developer and user tasks for avrpid: `invoke --list` shows them, `invoke --help TASK` explains one."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from invoke import Context, Exit, task

from avrpid.gen import cli, config
from avrpid.report import pil_report, reports
from avrpid.targets import avrbuild, toolchain
from avrpid.targets.paths import BUILD, DEFAULT_CONFIG, REPO

DEFAULT_HEADER = BUILD / "pid_config.h"


def _relative(path: Path) -> str:
    try:
        return path.resolve().relative_to(REPO).as_posix()
    except ValueError:
        return str(path)


@task
def setup(c: Context) -> None:
    """Install what is missing of the Debian AVR toolchain (gcc-avr avr-libc binutils-avr simavr
    libsimavr-dev), of arduino-builder and arduino-core-avr (the Arduino tests), of clang and its
    sanitizer runtime (the host tests' second UBSan build), of frama-c-base (`invoke prove`), and of
    chromium, which the report's browser test uses."""
    everything = toolchain.PACKAGES + toolchain.BROWSER_PACKAGES
    missing = toolchain.missing_packages(everything)
    if not missing:
        print("AVR toolchain and chromium: complete")
        return
    if os.geteuid() != 0:
        raise Exit(f"avrpid: missing {' '.join(missing)}; as root, run: {toolchain.SETUP_COMMAND}", code=2)
    environment = {"DEBIAN_FRONTEND": "noninteractive"}
    c.run("apt-get update -qq", env=environment)
    c.run(f"apt-get install -y -qq {' '.join(missing)}", env=environment)
    still_missing = toolchain.missing_packages(everything)
    if still_missing:
        raise Exit(f"avrpid: apt-get finished but {' '.join(still_missing)} is still missing", code=1)


@task
def check_toolchain(c: Context) -> None:
    """Fail with the install command unless the AVR toolchain and libsimavr are present."""
    try:
        toolchain.require()
    except toolchain.ToolchainMissing as error:
        raise Exit(f"avrpid: {error}", code=2) from None


@task
def gen(c: Context, config_file: str = _relative(DEFAULT_CONFIG), output: str = _relative(DEFAULT_HEADER)) -> None:
    """Generate pid_config.h from a TOML configuration (default: the shipped example)."""
    BUILD.mkdir(exist_ok=True)
    status = cli.main(["gen", config_file, "-o", output])
    if status:
        raise Exit(code=status)


def _demo(config_file: str, optimisation: str) -> Path:
    gen(Context(), config_file, _relative(DEFAULT_HEADER))
    parsed = config.load(config_file)
    target = avrbuild.Target(parsed.mcu, optimisation, parsed.f_cpu)
    try:
        return avrbuild.demo_app(DEFAULT_HEADER, target)
    except avrbuild.BuildError as error:
        raise Exit(f"avrpid: demo build failed:\n{error}", code=1) from None


@task(pre=[check_toolchain])
def size(c: Context, config_file: str = _relative(DEFAULT_CONFIG)) -> None:
    """Print avr-size of the demo firmware, the bytes of pid_step with the libgcc helpers it calls, the flash
    a firmware links for the functions it calls (footprint.FLASH_FLOORS), and what several controllers in
    one firmware cost against one build each."""
    from avrpid.report import footprint

    _, text = reports.size_report(_demo(config_file, "-Os"))
    print(text)
    _, text = footprint.floor_report()
    print(text)
    _, text = footprint.footprint_report()
    print(text)


@task(pre=[check_toolchain])
def cycles(c: Context, check: bool = False) -> None:
    """Print exact simavr cycles per pid_step call for every report configuration and build, also as JSON.

    The budget configuration (firmware/config/default.toml: PID, output limits, clamping) runs on
    ATmega328P -Os/-O2 and ATtiny85 -Os, each with the assembly kernel and with the portable C; the
    same loop with every feature on, as a PI, and as a PI whose integral needs 48 bits, on ATmega328P -Os
    (the last also on ATtiny85). Kernel rows also give the longest path through the kernel ("bound").
    Then pid_params_from_gains()'s cycles on the Arduino general controller, over random points of its
    domain, each compared with the specification.
    With --check, fail unless every build is bit-exact (pid_params_from_gains() too), the workload runs
    all of each kernel both ways at every branch, every gated cycle budget of reports.CYCLE_BUDGETS holds
    (by the worst case and, where there is one, by the longest path), pid_step with its helpers fits
    reports.SIZE_BUDGET, and every gated flash floor of footprint.FLASH_FLOORS holds.
    """
    from avrpid.report import gains

    rows, text = reports.cycle_report()
    print(text)
    gains_rows, gains_text = gains.gains_report()
    print(gains_text)
    if check:
        from avrpid.report import footprint

        size_rows, _ = reports.size_report(_demo(_relative(DEFAULT_CONFIG), "-Os"))
        floor_rows, _ = footprint.floor_report()
        failures = (reports.budget_failures(rows) + reports.size_failures(size_rows)
                    + footprint.floor_failures(floor_rows)
                    + [f"pid_params_from_gains on {row.target} is not bit-exact" for row in gains_rows
                       if not row.bit_exact])
        if failures:
            raise Exit("avrpid: cycle check failed:\n  " + "\n  ".join(failures), code=1)
        print("cycle check: every build bit-exact; every kernel covered; every gated budget met "
              "(the budget column shows the reported ones)")


@task(pre=[check_toolchain])
def build(c: Context, config_file: str = _relative(DEFAULT_CONFIG), optimisation: str = "-Os") -> None:
    """Generate the header from CONFIG_FILE, build the demo firmware for its MCU, and print size and cycles."""
    elf = _demo(config_file, optimisation)
    print(f"built {_relative(elf)}")
    _, size_text = reports.size_report(elf)
    print(size_text)
    cycles(c)


def _scenarios(scenario: list[str]) -> list[Path]:
    return [Path(path) for path in scenario] or pil_report.default_scenarios()


def _run_scenarios(scenario: list[str]) -> list[pil_report.ScenarioResult]:
    try:
        return pil_report.run_all(_scenarios(scenario))
    except config.ConfigError as error:
        raise Exit(f"avrpid: error: {error}", code=2) from None


@task(pre=[check_toolchain], iterable=["scenario"])
def pil(c: Context, scenario: list[str] | None = None) -> None:
    """Run the demo firmware in simavr against the scenarios' plants (default: firmware/scenarios/*.toml).

    Fails unless the firmware's outputs equal pid_step on the host sample for sample and every bound holds.
    Give --scenario PATH (repeatable) to run chosen scenario files.
    """
    results = _run_scenarios(scenario or [])
    print(pil_report.summary(results))
    print(f"-> {_relative(pil_report.write_json(results))}")
    if not all(result.passed for result in results):
        raise Exit("avrpid: PIL bounds failed", code=1)


@task(pre=[check_toolchain], iterable=["scenario"])
def report(c: Context, scenario: list[str] | None = None) -> None:
    """Write build/reports/index.html: PIL step-response plots, bounds, factors, size and cycle tables."""
    from avrpid.report import page as report_page  # matplotlib is the optional `plot` extra

    results = _run_scenarios(scenario or [])
    print(pil_report.summary(results))
    cycle_rows, cycle_text = reports.cycle_report()
    print(cycle_text)
    demo = _demo(_relative(DEFAULT_CONFIG), "-Os")
    size_rows, size_text = reports.size_report(demo)
    print(size_text)
    print(f"report: {_relative(report_page.build(results, cycle_rows, size_rows, demo))}")
    if not scenario:  # the documents show every default scenario, so a chosen few do not rewrite them
        pil_report.write_json(results)
        _write_docs()


def _write_docs() -> None:
    from avrpid.report import docs as documents

    changed = documents.write()
    print("docs: " + (", ".join(_relative(path) for path in changed) + " rewritten" if changed
                      else "docs/performance.md and README.md's table unchanged"))


@task(pre=[check_toolchain])
def docs(c: Context) -> None:
    """Measure cycles, sizes and every default PIL scenario into build/reports/*.json, then write
    docs/performance.md and README.md's performance table from that JSON, and docs/accuracy.md and
    README.md's accuracy line from the closed loops, docs/tuning.md's acceptance table, and
    docs/verification.md's table of proof runs from build/reports/proof.json (proving anew where the
    sources changed since), and docs/autotune.md's tables from the autotuning scenarios in the loop. The
    tests check each against a fresh measurement."""
    from avrpid.gen import header
    from avrpid.report import accuracy, autotune_report, proof
    from avrpid.report import docs as documents

    documents.measure()
    _write_docs()
    header.write_if_changed(REPO / "docs" / "accuracy.md", accuracy.page(lambda line: print(line, file=sys.stderr)))
    readme = REPO / "README.md"
    header.write_if_changed(readme, accuracy.readme_with_summary(readme.read_text(encoding="utf-8")))
    print("docs: docs/accuracy.md and README.md's accuracy line rewritten")
    c.run(f"{sys.executable} -m avrpid.tune.acceptance docs/tuning.md", pty=False)
    try:
        changed = proof.write_docs()
    except proof.ProofUnavailable as error:
        raise Exit(f"avrpid: {error}", code=2) from None
    print(f"docs: docs/verification.md's proof table {'rewritten' if changed else 'unchanged'}")
    print(f"docs: docs/autotune.md's tables {'rewritten' if autotune_report.write_docs() else 'unchanged'}")


@task(pre=[check_toolchain])
def bench(c: Context) -> None:
    """Measure closed-loop steps per second (C batch, pure Python, simple-pid) and PIL speed against real time.

    Wall-clock figures for this machine, written to build/reports/bench.json; no test depends on them.
    """
    from avrpid.report import bench as benchmarks

    print(benchmarks.report())


@task
def prove(c: Context, again: bool = False, config_file: str = "") -> None:
    """Prove the portable C free of runtime errors with Frama-C's Eva (proof.PROOF_CONFIGS: every feature
    set, each layout, with AVR's 16-bit int and with the host's), gains-to-parameters included.

    Fails unless every run has 0 alarms, proves every logical property, gets no error or warning from
    Frama-C, finds no recursion and reaches every function gcc compiles for its feature set. Writes
    build/reports/proof.json, whose table `invoke docs` puts in docs/verification.md. Where proof.json
    was made from the same sources, headers, Frama-C and gcc, its runs stand (Eva is deterministic);
    --again analyses anew. With --config-file F, the same proof for your own configuration instead, every
    layout with both machdeps (proof.json is left as it is).
    """
    from avrpid.gen import config
    from avrpid.gen.generator import UsageError
    from avrpid.report import proof

    try:
        toolchain.require_frama_c()
        if config_file:
            results = proof.prove_all(configs=((Path(config_file).stem, Path(config_file)),))
        else:
            results = proof.current_results(again)
    except config.ConfigError as error:
        raise Exit(f"avrpid: error: {config_file}: {error}", code=2) from None
    except (toolchain.ToolchainMissing, proof.ProofUnavailable, UsageError) as error:
        raise Exit(f"avrpid: {error}", code=2) from None
    print(proof.text_report(results))
    if not config_file:
        print(f"-> {_relative(proof.PROOF_JSON)}")
    problems = proof.failures(results)
    if problems:
        raise Exit("avrpid: proof failed:\n  " + "\n  ".join(problems), code=1)
    print("proof: every run has 0 alarms, no recursion, and reaches every function compiled in")


@task
def lint(c: Context) -> None:
    """Check the Python sources with ruff (configured in pyproject.toml)."""
    result = c.run(f"{sys.executable} -m ruff check --quiet .", warn=True, pty=False)
    if result.exited:
        raise Exit("avrpid: ruff found problems (see above)", code=1)


@task(pre=[check_toolchain, lint, prove])
def test(c: Context, quick: bool = False, pytest_args: str = "") -> None:
    """Prove the C free of runtime errors (`invoke prove`), then run the whole test suite (host, UBSan,
    simavr, closed loop). --quick runs fewer random examples."""
    environment = {"AVRPID_TEST_PROFILE": "quick" if quick else "full"}
    result = c.run(f"{sys.executable} -m pytest {pytest_args}", env=environment, warn=True, pty=False)
    if result.exited:
        raise Exit(f"avrpid: tests failed (pytest exit {result.exited})", code=result.exited)


@task
def arduino(c: Context, output: str = _relative(BUILD / "arduino" / "avrpid"), compile_examples: bool = False,
            zip_file: bool = False) -> None:
    """Package the Arduino library (1.5 format) from firmware/ into OUTPUT: library.properties and
    library.json with avrpid's version, src/ (the general controller, and the headers with which a sketch
    compiles its own from its pid_config.h) and examples/.

    With --zip-file, also write the folder as avrpid-VERSION.zip beside it: what a release gives users, who
    install it with the IDE's "Add .ZIP Library" and need no Python.

    With --compile-examples, also copy each example to build/arduino-examples/, generate its pid_config.h
    there with avrpid gen where it has a pid_config.toml, and compile it with arduino-builder for the Uno and
    the Mega 2560 against OUTPUT's folder as the libraries folder, printing flash and RAM. `invoke setup`
    installs arduino-builder.
    """
    from avrpid.targets import arduino as library

    work = BUILD / "arduino-examples"
    try:
        written = library.package(Path(output))
        print(f"Arduino library: {_relative(written)}")
        if zip_file:
            print(f"Arduino library zip: {_relative(library.release_zip(written))}")
        if not compile_examples:
            return
        for example in library.examples():
            sketch = library.sketch_with_header(example, work / example.name)
            for board in library.BOARDS:
                elf = library.compile_sketch(sketch, board, work / f"{example.name}-{board.name}",
                                             [written.parent], work / "cache")
                sizes = avrbuild.section_sizes(elf)
                print(f"{example.name} on {board.fqbn}: {sizes.flash} bytes of flash, {sizes.ram} of RAM "
                      f"-> {_relative(elf)}")
    except toolchain.ToolchainMissing as error:
        raise Exit(f"avrpid: {error}", code=2) from None
    except avrbuild.BuildError as error:
        raise Exit(f"avrpid: Arduino build failed:\n{error}", code=1) from None
