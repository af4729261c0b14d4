"""The proof of no runtime error (Frama-C's Eva, `invoke prove`): every run passes, the documents show today's
runs, and the checks catch what they exist for: a real overflow, recursion, a function left unreached."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from avrpid.report import proof
from avrpid.targets import toolchain
from avrpid.targets.paths import FIRMWARE

SOURCES = FIRMWARE / "src"
FILTERED = FIRMWARE / "config" / "pid_filter.toml"
DEFAULT = FIRMWARE / "config" / "default.toml"


@pytest.fixture(scope="module")
def results() -> list[proof.ProofResult]:
    """proof.json where `invoke prove` (which `invoke test` runs first) made it from today's sources, else a
    new proof."""
    toolchain.require_frama_c()
    return proof.current_results()


def test_every_feature_set_is_proven_free_of_runtime_errors(results: list[proof.ProofResult]) -> None:
    assert proof.failures(results) == []
    assert {(result.config, result.layout, result.machdep) for result in results} == {
        (run.shown, run.layout, run.machdep) for run in proof.runs()}
    # Each feature set with AVR's 16-bit int and the host's; the gains function is among what is reached,
    # and the autotuner's runs reach its every step and the exact integers it shares.
    for group in proof.by_config(results):
        assert group.compiled and set(group.compiled) <= set(group.reached), group.config
        expected = ({"pid_autotune_step", "pid_autotune_gains", "pid_exact_multiply"}
                    if group.feature_set == proof.AUTOTUNE_FEATURE_SET else
                    {"params_from_gains_any_layout", "pid_step_special_l0", "pid_set_params_l0"})
        assert expected <= set(group.reached)
    assert {group.machdep for group in proof.by_config(results)} == set(proof.MACHDEPS)


def test_the_documented_runs_are_todays_proof(results: list[proof.ProofResult]) -> None:
    committed = proof.table_block(proof.VERIFICATION.read_text(encoding="utf-8"))
    assert proof.without_times(committed) == proof.without_times(proof.table(results)), (
        "the proof runs changed: run `invoke docs` and commit docs/verification.md")


def _copy_of_sources(tmp_path: Path, file: str, old: str, new: str) -> Path:
    copy = tmp_path / "src"
    shutil.copytree(SOURCES, copy)
    text = (copy / file).read_text(encoding="utf-8")
    assert text.count(old) == 1, old
    (copy / file).write_text(text.replace(old, new), encoding="utf-8")
    return copy


def test_the_filter_products_overflow_bug_is_an_alarm_with_a_32_bit_int_only(tmp_path: Path) -> None:
    """The low half of distance × filter_factor formed from two uint16_t: they promote to a signed 32-bit int,
    which a factor above 32768 overflows; a 16-bit int promotes them to unsigned int, which wraps."""
    toolchain.require_frama_c()
    buggy = _copy_of_sources(tmp_path, "pid_terms_int64.inc",
                             "(uint16_t)((uint32_t)(uint16_t)(uint32_t)distance * params->filter_factor)",
                             "(uint16_t)((uint16_t)(uint32_t)distance * params->filter_factor)")
    host = proof.prove(proof.ProofRun("filter", FILTERED, 0, "x86_64"), source_directory=buggy)
    avr = proof.prove(proof.ProofRun("filter", FILTERED, 0, "x86_16"), source_directory=buggy)
    assert host.alarms > 0 and not proof.by_config([host])[0].proven
    assert avr.alarms == 0


def test_a_mode_change_step_that_calls_pid_step_is_recursion(tmp_path: Path) -> None:
    toolchain.require_frama_c()
    recursive = _copy_of_sources(tmp_path, "pid_special_kernel.inc", "    pid_automatic_step, PID_KERNEL_PROPORTIONAL",
                                 "    pid_step, PID_KERNEL_PROPORTIONAL")
    result = proof.prove(proof.ProofRun("default", DEFAULT, 0, "x86_16"), source_directory=recursive)
    assert result.recursion and not proof.by_config([result])[0].proven


def test_a_function_the_harness_never_reaches_fails_the_proof(tmp_path: Path) -> None:
    """Without manual mode in the harness, pid_set_manual() is compiled but not analysed: not proven."""
    toolchain.require_frama_c()
    text = proof.HARNESS.read_text(encoding="utf-8")
    call = "            PROOF_CALL(proof_set_manual(&state, any_int16()))\n"
    assert text.count(call) == 1
    harness = tmp_path / "harness.c"
    harness.write_text(text.replace(call, ""), encoding="utf-8")
    result = proof.prove(proof.ProofRun("default", DEFAULT, 0, "x86_16"), harness=harness)
    group = proof.by_config([result])[0]
    assert result.alarms == 0 and "pid_set_manual_l0" in group.missed and not group.proven


def test_a_configuration_of_ones_own_is_proven_and_a_missing_one_exits_2(tmp_path: Path) -> None:
    """`invoke prove --config-file F`: every layout of the user's header, with both machdeps."""
    toolchain.require_frama_c()
    own = tmp_path / "heater.toml"
    own.write_text("[pid]\nsample_period = 0.5\nkp = 8.0\nti = 120.0\ntd = 10.0\nn = 5\n"
                   "[output]\nmin = 0\nmax = 255\n", encoding="utf-8")
    results = proof.prove_all(configs=(("heater", own),))
    assert {result.machdep for result in results} == set(proof.MACHDEPS)
    assert proof.failures(results) == [] and all(result.alarms == 0 for result in results)
    missing = tmp_path / "missing.toml"
    completed = subprocess.run([sys.executable, "-m", "invoke", "prove", "--config-file", str(missing)],
                               cwd=proof.REPO, capture_output=True, text=True, check=False)
    assert completed.returncode == 2 and str(missing) in completed.stderr
