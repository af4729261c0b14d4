"""Frama-C's Eva over the portable C: no runtime error for any input (`invoke prove`, proof.json).

Each run analyses firmware/proof/harness.c with pid.c and pid_gains.c for one layout of one configuration,
with one machdep: x86_16, whose 16-bit `int` is AVR's, and x86_64, the host's. The harness draws every
value of every input at once (gains and parameters of any bits, any int16 inputs, any call sequence), so
a run without alarms proves the absence of undefined behaviour for all of them.

A run passes with 0 alarms, every logical property proven, no error or warning of Frama-C, no recursion
and every function that gcc compiles for that feature set reached by the analysis; the functions Eva
does not reach are those the configuration compiles out (gcc, building the same sources with the same
header, emits no code for them, out of line or inlined).
"""

from __future__ import annotations

import functools
import hashlib
import json
import re
import shutil
import subprocess
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

from avrpid.gen import generator
from avrpid.targets.paths import (
    AUTOTUNE_SOURCE,
    BUILD,
    DEFAULT_CONFIG,
    FIRMWARE,
    GAINS_SOURCE,
    INCLUDE,
    LIBRARY_SOURCES,
    REPO,
    REPORTS,
    library_files,
)

HARNESS = FIRMWARE / "proof" / "harness.c"
#: The relay autotuner's harness: any experiment, any readings, any rule (with pid_gains.c, whose exact
#: integers the autotuner shares), on the example configuration's pid_gains_t.
AUTOTUNE_HARNESS = FIRMWARE / "proof" / "autotune_harness.c"
AUTOTUNE_FEATURE_SET = "relay autotuner (pid_autotune.c), any experiment and rule"
#: AVR's 16-bit int, and the host's.
MACHDEPS = ("x86_16", "x86_64")
#: Eva's precision: the lowest at which every run has no alarm (higher ones take minutes and prove the same).
EVA_PRECISION = 1
#: Concurrent Frama-C processes: the machine's two cores.
JOBS = 2
PROOF_JSON = REPORTS / "proof.json"

#: The feature sets proven, by the configurations that have them, and with them a spread of fixed scalings
#: (a layout whose scaling is run-time data is proven for every scaling at once).
PROOF_CONFIGS: tuple[tuple[str, Path], ...] = (
    ("PID + limits + clamping (the kernel's features)", FIRMWARE / "config" / "default.toml"),
    ("PI", FIRMWARE / "config" / "pi.toml"),
    ("PI, 64-bit integral", FIRMWARE / "config" / "slow_integral.toml"),
    ("PID + filter + clamping", FIRMWARE / "config" / "pid_filter.toml"),
    ("filtered PID, 64-bit integral", FIRMWARE / "config" / "filtered.toml"),
    ("every feature", FIRMWARE / "config" / "all_features.toml"),
    ("quadcopter: three layouts in one firmware", FIRMWARE / "config" / "quadcopter.toml"),
    ("Arduino general controller (run-time scaling)", FIRMWARE / "arduino" / "general.toml"),
    ("P only", REPO / "host_tests" / "configs" / "p_only.toml"),
    ("PI, reverse-acting", REPO / "host_tests" / "configs" / "pi_reverse.toml"),
    ("derivative on error (c = 1)", REPO / "host_tests" / "configs" / "error_derivative.toml"),
    ("reverse-acting, P on measurement", REPO / "host_tests" / "configs" / "fast_reverse_pom.toml"),
    ("integral 16 bits finer", REPO / "host_tests" / "configs" / "fine_integral.toml"),
    ("full int16 range", REPO / "host_tests" / "configs" / "full_range.toml"),
    ("slow loop", REPO / "host_tests" / "configs" / "slow.toml"),
    ("weights without a filter, back-calculation, run-time scaling", FIRMWARE / "proof" / "weights_run_time.toml"),
    ("reverse-acting, b = 0, c = 1, filter, back-calculation, 64-bit integral",
     FIRMWARE / "proof" / "reverse_filtered.toml"),
    ("filter, back-calculation, 64-bit integral, run-time scaling", FIRMWARE / "proof" / "tracking_run_time.toml"),
    ("the kernel's features, run-time scaling", FIRMWARE / "proof" / "kernel_run_time.toml"),
    ("the kernel's features, 64-bit integral, run-time scaling", FIRMWARE / "proof" / "kernel_run_time_wide.toml"),
)


class ProofUnavailable(RuntimeError):
    """Frama-C could not run (not installed, or a source it cannot parse)."""


@dataclass(frozen=True)
class ProofRun:
    feature_set: str
    config: Path
    layout: int
    machdep: str
    autotune: bool = False  # the autotuner's harness and sources instead of the controller's

    @property
    def shown(self) -> str:
        """What the table's configuration column names: the configuration, or the autotuner's source."""
        return _shown(AUTOTUNE_SOURCE) if self.autotune else _shown(self.config)


@dataclass(frozen=True)
class ProofResult:
    feature_set: str
    config: str  # relative to the repository
    layout: int
    machdep: str
    alarms: int
    unproven: int  # logical properties Eva left unknown or found invalid
    messages: int  # errors and warnings of Eva and the Frama-C kernel
    recursion: bool
    compiled: tuple[str, ...]  # the library's functions gcc emits for this feature set
    reached: tuple[str, ...]  # the functions Eva reached
    seconds: float


def _name(config_path: Path) -> str:
    """The folder and log name of a configuration's runs: its stem, or for one not in PROOF_CONFIGS (a
    user's, `invoke prove --config-file`), one that no other file shares."""
    if any(config_path.resolve() == path.resolve() for _, path in PROOF_CONFIGS):
        return config_path.stem
    return f"own-{config_path.stem}-{hashlib.sha256(str(config_path.resolve()).encode()).hexdigest()[:8]}"


def _shown(config_path: Path) -> str:
    try:
        return config_path.resolve().relative_to(REPO).as_posix()
    except ValueError:
        return str(config_path)


def header_for(config_path: Path) -> Path:
    """The configuration's pid_config.h, as `avrpid gen` writes it, under build/proof/."""
    output = BUILD / "proof" / _name(config_path) / "pid_config.h"
    output.parent.mkdir(parents=True, exist_ok=True)
    generator.generate(config_path, output)
    return output


def layout_count(header: Path) -> int:
    return len(re.findall(r"^#define PID_L\d+_SUM_SHIFT ", header.read_text(encoding="utf-8"), re.MULTILINE))


def runs(configs: tuple[tuple[str, Path], ...] = PROOF_CONFIGS) -> list[ProofRun]:
    """Every run: each layout of each configuration, with each machdep."""
    controllers = [ProofRun(title, path, layout, machdep) for title, path in configs
                   for layout in range(layout_count(header_for(path))) for machdep in MACHDEPS]
    if configs != PROOF_CONFIGS:
        return controllers
    return controllers + [ProofRun(AUTOTUNE_FEATURE_SET, DEFAULT_CONFIG, 0, machdep, autotune=True)
                          for machdep in MACHDEPS]


SOURCE_DIRECTORY = FIRMWARE / "src"


def _include_flags(header: Path, source_directory: Path) -> list[str]:
    return [f"-I{header.parent}", f"-I{INCLUDE}", f"-I{source_directory}"]


def _sources(source_directory: Path, autotune: bool = False) -> list[Path]:
    """The library's sources (LIBRARY_SOURCES), or their namesakes in a copy of firmware/src; for the
    autotuner, pid_autotune.c and the pid_gains.c it shares code with."""
    names = [AUTOTUNE_SOURCE.name, GAINS_SOURCE.name] if autotune else [source.name for source in LIBRARY_SOURCES]
    return [source_directory / name for name in names]


def eva_command(run: ProofRun, harness: Path = HARNESS, source_directory: Path = SOURCE_DIRECTORY) -> list[str]:
    header = header_for(run.config)
    defines = " ".join([*_include_flags(header, source_directory), f"-DPROOF_LAYOUT={run.layout}"])
    # pid_autotune_result() fills its result only where it returns done: those states stay apart.
    splits = ("pid_autotune_result:1" if run.autotune else
              f"set_params_any_layout:0,pid_set_params_l{run.layout}:0")
    return [
        "frama-c", "-machdep", run.machdep, f"-cpp-extra-args={defines}",
        *map(str, _sources(source_directory, run.autotune)), str(AUTOTUNE_HARNESS if run.autotune else harness),
        "-eva", "-eva-precision", str(EVA_PRECISION),
        # The equality domain keeps what a branch learns of an expression (value < 2^(30 − shift)) for the
        # same expression later, each split shift apart.
        "-eva-domains", "cvalue,equality,symbolic-locations",
        # pid_set_params() refuses another scaling where it is fixed and changes nothing: its states that
        # succeeded and those that did not stay apart, as the harness keeps those of each set of flags.
        "-eva-split-return-function", splits,
        "-then", "-metrics", "-metrics-eva-cover",
    ]


_ALARMS = re.compile(r"^\s*(\d+) alarms? generated by the analysis", re.MULTILINE)
_PROPERTIES = re.compile(r"^\s*(?:Assertions|Preconditions|Postconditions|Termination|Logic)\w*\s+(\d+) valid\s+"
                         r"(\d+) unknown\s+(\d+) invalid", re.MULTILINE)
_MESSAGES = re.compile(r"by the (?:Eva analyzer|Frama-C kernel):\s+(\d+) errors?\s+(\d+) warnings?")
_REACHED = re.compile(r"^\s+([A-Za-z_]\w*): \d+ stmts? out of \d+", re.MULTILINE)


def parse(log: str) -> tuple[int, int, int, bool, tuple[str, ...]]:
    """Alarms, unproven properties, errors and warnings, recursion and the reached functions, from a log."""
    alarms = _ALARMS.search(log)
    if alarms is None:
        raise ProofUnavailable("Eva printed no summary:\n" + log[-3000:])
    unproven = sum(int(unknown) + int(invalid) for _, unknown, invalid in _PROPERTIES.findall(log))
    messages = sum(int(errors) + int(warnings) for errors, warnings in _MESSAGES.findall(log))
    recursion = re.search(r"recursive call", log, re.IGNORECASE) is not None
    statements = log[log.index("Statements analyzed by Eva"):] if "Statements analyzed by Eva" in log else ""
    return int(alarms.group(1)), unproven, messages, recursion, tuple(sorted(set(_REACHED.findall(statements))))


_DIE = re.compile(r"^ <(\d+)><([0-9a-f]+)>: Abbrev Number: \d+ \((DW_TAG_\w+)\)")
_ATTRIBUTE = re.compile(r"^\s+<[0-9a-f]+>\s+(DW_AT_\w+)\s*:\s*(.*)$")


def compiled_functions(header: Path, source_directory: Path = SOURCE_DIRECTORY,
                       autotune: bool = False) -> tuple[str, ...]:
    """The library's functions gcc emits for the header's feature sets: out of line or inlined somewhere.

    Built for the host at -O1 without optional inlining, so each function gcc keeps appears in its debug
    information as a function with code or as an inlined instance. Once per header and sources: the runs
    of one configuration with each machdep, and of each of its layouts, share it."""
    contents = hashlib.sha256(header.read_bytes())
    for path in sorted(source_directory.iterdir()):
        contents.update(path.read_bytes())
    return _compiled_functions(header, source_directory, contents.hexdigest(), autotune)


@functools.cache
def _compiled_functions(header: Path, source_directory: Path, contents: str, autotune: bool) -> tuple[str, ...]:
    """compiled_functions(); ``contents``, the digest of what gcc reads, only keys the cache. For the
    autotuner, pid_autotune.c's functions: pid_gains.c's beyond the ones it calls are the controller runs'."""
    names: set[str] = set()
    with tempfile.TemporaryDirectory() as directory:
        for source in _sources(source_directory, autotune)[:1] if autotune else _sources(source_directory):
            obj = Path(directory) / f"{source.stem}.o"
            subprocess.run(["gcc", "-std=c99", "-O1", "-fno-inline", "-g", "-c",
                            *_include_flags(header, source_directory),
                            str(source), "-o", str(obj)], check=True, capture_output=True, text=True)
            dump = subprocess.run(["readelf", "--debug-dump=info", str(obj)], check=True, capture_output=True,
                                  text=True).stdout
            names |= _emitted(dump)
    return tuple(sorted(names))


def _emitted(dump: str) -> set[str]:
    dies: dict[str, dict[str, str]] = {}
    current: dict[str, str] | None = None
    for line in dump.splitlines():
        die = _DIE.match(line)
        if die:
            current = {"tag": die.group(3)}
            dies[die.group(2)] = current
            continue
        attribute = _ATTRIBUTE.match(line)
        if attribute and current is not None:
            current[attribute.group(1)] = attribute.group(2).strip()

    def name_of(die: dict[str, str]) -> str | None:
        if "DW_AT_name" in die:
            return die["DW_AT_name"].rsplit(": ", 1)[-1].strip()
        origin = re.search(r"<0x([0-9a-f]+)>", die.get("DW_AT_abstract_origin", ""))
        return name_of(dies[origin.group(1)]) if origin and origin.group(1) in dies else None

    emitted: set[str] = set()
    for die in dies.values():
        with_code = die["tag"] == "DW_TAG_subprogram" and ("DW_AT_low_pc" in die or "DW_AT_ranges" in die)
        if with_code or die["tag"] == "DW_TAG_inlined_subroutine":
            name = name_of(die)
            if name:
                emitted.add(name)
    return emitted


def prove(run: ProofRun, harness: Path = HARNESS, source_directory: Path = SOURCE_DIRECTORY) -> ProofResult:
    """One run: Eva on the library's sources (those of ``source_directory``, a copy of firmware/src, where
    given) with ``harness``."""
    header = header_for(run.config)
    started = time.monotonic()
    try:
        completed = subprocess.run(eva_command(run, harness, source_directory), capture_output=True, text=True,
                                   check=False)
    except FileNotFoundError as error:
        raise ProofUnavailable("frama-c is not installed (Debian's frama-c-base; `invoke setup`)") from error
    seconds = time.monotonic() - started
    log = completed.stdout + completed.stderr
    log_path = BUILD / "proof" / f"{'autotune' if run.autotune else _name(run.config)}_l{run.layout}_{run.machdep}.log"
    if source_directory != SOURCE_DIRECTORY or harness != HARNESS:
        log_path = log_path.with_suffix(".variant.log")
    log_path.write_text(log, encoding="utf-8")
    if completed.returncode != 0 and _ALARMS.search(log) is None:
        raise ProofUnavailable(f"frama-c failed (exit {completed.returncode}); see {log_path}:\n{log[-3000:]}")
    alarms, unproven, messages, recursion, reached = parse(log)
    return ProofResult(run.feature_set, run.shown, run.layout, run.machdep, alarms, unproven, messages, recursion,
                       compiled_functions(header, source_directory, run.autotune), reached, round(seconds, 1))


def _version(command: list[str]) -> str:
    try:
        return subprocess.run(command, capture_output=True, text=True, check=False).stdout
    except FileNotFoundError:
        return "missing"


def sources_digest() -> str:
    """What a proof depends on: the library's sources, the harness, the headers the generator writes for
    the configurations, this driver, and the versions of Frama-C and gcc."""
    digest = hashlib.sha256()
    headers = [header_for(path) for _, path in PROOF_CONFIGS]
    for path in [*library_files(), HARNESS, AUTOTUNE_HARNESS, header_for(DEFAULT_CONFIG), *headers, Path(__file__)]:
        digest.update(path.read_bytes())
    digest.update(_version(["frama-c", "-version"]).encode())
    digest.update(_version(["gcc", "--version"]).encode())
    return digest.hexdigest()


def require_tools() -> None:
    """Raise ProofUnavailable unless the host's gcc and readelf, which tell what is compiled, are present."""
    missing = [tool for tool in ("gcc", "readelf") if shutil.which(tool) is None]
    if missing:
        raise ProofUnavailable(f"{' and '.join(missing)} missing: the proof compares what Eva reaches with what "
                               "the host's gcc compiles (Debian's gcc and binutils)")


def prove_all(jobs: int = JOBS, configs: tuple[tuple[str, Path], ...] = PROOF_CONFIGS) -> list[ProofResult]:
    """Every run of ``configs`` (the product's by default; `invoke prove --config-file` passes one of a
    user's), ``jobs`` at a time."""
    require_tools()
    every = runs(configs)
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(prove, every))


def write_json(results: list[ProofResult], path: Path = PROOF_JSON) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"sources": sources_digest(), "runs": [asdict(result) for result in results]},
                               indent=1) + "\n", encoding="utf-8")
    return path


def load_json(path: Path = PROOF_JSON) -> tuple[str, list[ProofResult]]:
    """The digest of the sources a proof.json was made from, and its results."""
    data = json.loads(path.read_text(encoding="utf-8"))
    results = [ProofResult(**{**entry, "compiled": tuple(entry["compiled"]), "reached": tuple(entry["reached"])})
               for entry in data["runs"]]
    return data["sources"], results


@dataclass(frozen=True)
class ConfigProof:
    """The runs of one configuration with one machdep: each layout's, whose functions together are the
    firmware's."""
    feature_set: str
    config: str
    machdep: str
    layouts: int
    alarms: int
    unproven: int
    messages: int
    recursion: bool
    compiled: tuple[str, ...]
    reached: tuple[str, ...]
    seconds: float

    @property
    def missed(self) -> tuple[str, ...]:
        """Functions gcc compiles for the firmware that no run of its layouts reached."""
        return tuple(sorted(set(self.compiled) - set(self.reached)))

    @property
    def proven(self) -> bool:
        return not (self.alarms or self.unproven or self.messages or self.recursion or self.missed)


def by_config(results: list[ProofResult]) -> list[ConfigProof]:
    """The results grouped by configuration and machdep, in their order."""
    groups: dict[tuple[str, str], list[ProofResult]] = {}
    for result in results:
        groups.setdefault((result.config, result.machdep), []).append(result)
    return [ConfigProof(runs_[0].feature_set, config, machdep, len(runs_), sum(run.alarms for run in runs_),
                        sum(run.unproven for run in runs_), sum(run.messages for run in runs_),
                        any(run.recursion for run in runs_),
                        tuple(sorted(set().union(*(run.compiled for run in runs_)))),
                        tuple(sorted(set().union(*(run.reached for run in runs_)))),
                        round(sum(run.seconds for run in runs_), 1))
            for (config, machdep), runs_ in groups.items()]


def failures(results: list[ProofResult]) -> list[str]:
    problems = []
    for group in by_config(results):
        if group.proven:
            continue
        what = [f"{group.alarms} alarms" if group.alarms else "",
                f"{group.unproven} unproven properties" if group.unproven else "",
                f"{group.messages} Frama-C errors or warnings" if group.messages else "",
                "recursion" if group.recursion else "",
                f"not reached: {', '.join(group.missed)}" if group.missed else ""]
        problems.append(f"{group.config} ({group.machdep}): " + "; ".join(part for part in what if part))
    return problems


def _reached(group: ConfigProof) -> str:
    return f"{len(set(group.compiled) & set(group.reached))} of {len(group.compiled)}"


def frama_c_version() -> str:
    return _version(["frama-c", "-version"]).strip() or "missing"


def table(results: list[ProofResult]) -> str:
    """The Markdown table of runs, in docs/verification.md, after the Frama-C version that made them."""
    unproven = sum(result.unproven for result in results)
    messages = sum(result.messages for result in results)
    recursive = sum(result.recursion for result in results)
    lines = [f"Frama-C {frama_c_version()}; {len(results)} runs, with {unproven} unproven properties, {messages} "
             f"errors or warnings of Frama-C and {recursive} recursions in all:", "",
             "| feature set | configuration | machdep | alarms | functions reached | time |",
             "|---|---|---|---:|---:|---:|"]
    for group in by_config(results):
        lines.append(f"| {group.feature_set} | `{group.config}` | {group.machdep} | {group.alarms} | "
                     f"{_reached(group)} | {group.seconds:.0f} s |")
    return "\n".join(lines) + "\n"


def text_report(results: list[ProofResult]) -> str:
    lines = [f"{'configuration':<42} {'layouts':>7} {'machdep':<7} {'alarms':>6} {'functions reached':>17} "
             f"{'time':>6}"]
    for group in by_config(results):
        lines.append(f"{group.config:<42} {group.layouts:>7} {group.machdep:<7} {group.alarms:>6} "
                     f"{_reached(group):>17} {group.seconds:>5.1f}s")
    total = sum(result.seconds for result in results)
    lines.append(f"{len(results)} runs, {total:.0f} s of analysis on {JOBS} cores")
    return "\n".join(lines)


VERIFICATION = REPO / "docs" / "verification.md"
BEGIN = "<!-- proof:begin -->"
END = "<!-- proof:end -->"
_BLOCK = re.compile(rf"(?<={re.escape(BEGIN)}\n).*?(?=^{re.escape(END)}$)", re.DOTALL | re.MULTILINE)


def current_results(again: bool = False) -> list[ProofResult]:
    """proof.json's results where it was made from today's sources, headers and tools (Eva is deterministic,
    so a new run would find the same); otherwise, or with ``again``, a new proof, written there."""
    if PROOF_JSON.exists() and not again:
        digest, results = load_json()
        if digest == sources_digest():
            return results
    results = prove_all()
    write_json(results)
    return results


def table_block(text: str) -> str:
    """What docs/verification.md holds between the proof markers."""
    match = _BLOCK.search(text)
    if match is None:
        raise ProofUnavailable(f"docs/verification.md has no {BEGIN} ... {END} block on lines of their own")
    return match.group(0)


def with_table(text: str, results: list[ProofResult]) -> str:
    table_block(text)
    return _BLOCK.sub(lambda _: table(results), text, count=1)


def write_docs(results: list[ProofResult] | None = None) -> bool:
    """docs/verification.md with the table of today's runs; True if the file changed."""
    text = VERIFICATION.read_text(encoding="utf-8")
    updated = with_table(text, results if results is not None else current_results())
    if updated == text:
        return False
    VERIFICATION.write_text(updated, encoding="utf-8")
    return True


def without_times(table_text: str) -> str:
    """The table with its wall-clock column blanked: what a new run must reproduce exactly."""
    return re.sub(r"\| [\d.]+ s \|$", "| |", table_text, flags=re.MULTILINE)
