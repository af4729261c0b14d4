"""The handlers of avrpid tune, margins and identify: read, check, compute, then write (or nothing)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from avrpid.gen import config, header
from avrpid.gen.config import ConfigError
from avrpid.sim import plants
from avrpid.tune import analysis, design, plots
from avrpid.tune import identify as identification

EXIT_BAD_INPUT = 2
#: From a checkout of avrpid, the command that adds matplotlib.
INSTALL_PLOT = "python3 -m pip install '.[plot]'"
NO_MATPLOTLIB = f"matplotlib is not installed, so no plot (from the avrpid checkout: {INSTALL_PLOT})"


class InputError(Exception):
    """A problem in one input file: printed as ``avrpid: error: <file>: <field>: <message>``."""

    def __init__(self, path: Path | str, error: ConfigError) -> None:
        super().__init__(f"{path}: {error}")


def error(message: str) -> int:
    print(f"avrpid: error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _same_file(first: Path, second: Path) -> bool:
    try:
        return first.resolve() == second.resolve() or (second.exists() and first.samefile(second))
    except OSError:
        return False


def check_output(output: Path | None, inputs: list[tuple[str, Path | None]], example: str,
                 option: str = "-o") -> None:
    """Refuse an output that is one of the inputs or lies in a missing directory, before anything is computed."""
    if output is None:
        return
    for role, path in inputs:
        if path is not None and _same_file(path, output):
            raise design.UsageError(f"{option} {output}: is the {role} itself; write to another file, e.g. "
                                    f"{option} {example}")
    if not output.parent.is_dir():
        raise design.UsageError(f"{option} {output}: directory {output.parent} does not exist; create it first")


def read_plant(path: Path) -> tuple[plants.Plant, str]:
    try:
        text = config.read_file(path)
        return plants.parse(text), text
    except ConfigError as problem:
        raise InputError(path, problem) from None


def _positive_number(name: str, value: float | None) -> None:
    if value is not None and not value > 0:
        raise design.UsageError(f"{name}: must be > 0 (got {value:g})")


def tune(arguments: argparse.Namespace) -> int:
    try:
        check_output(arguments.output, [("plant file", arguments.plant), ("base configuration", arguments.base)],
                     "tuned.toml")
        check_output(arguments.plot, [("plant file", arguments.plant), ("base configuration", arguments.base),
                                      ("configuration", arguments.output)], "tuned.png", "--plot")
        for name, value in (("--sample-period", arguments.sample_period), ("--step", arguments.step),
                            ("--load", arguments.load)):
            _positive_number(name, value)
        plant, plant_text = read_plant(arguments.plant)
        base = None
        if arguments.base is not None:
            try:
                base = design.read_base(config.read_file(arguments.base))
            except ConfigError as problem:
                raise InputError(arguments.base, problem) from None
        request = design.Request(arguments.rule, arguments.controller, arguments.sample_period, arguments.tau_c,
                                 arguments.closed_loop_time, arguments.ms)
        found = None
        try:
            if arguments.experiment:
                gains, found = design.experiment_gains(plant, request, progress=sys.stderr)
            else:
                gains = design.gains_for(plant, request)
        except ConfigError as problem:
            raise InputError(arguments.plant, problem) from None
        name = (arguments.output or Path("tuned configuration")).as_posix()
        text = design.configuration(gains, plant, arguments.plant.as_posix(), plant_text, request, base)
        try:
            derived = design.derive(text, name)
        except ConfigError as problem:
            raise InputError(name, problem) from None
        result = analysis.analyse(derived, plant, arguments.step, arguments.load)
    except InputError as problem:
        return error(str(problem))
    except design.UsageError as problem:
        return error(str(problem))
    lines = analysis.summary(result)
    head, body = text.split("\n\n", 1)
    text = head + "\n" + "".join(f"# {line}\n" for line in lines) + "\n" + body
    for warning in [*derived.warnings, *analysis.warnings(result, request.rule, request.design_ms)]:
        print(f"avrpid: warning: {name}: {warning}", file=sys.stderr)
    if found is not None:
        beside = arguments.plot or arguments.output
        _plot_experiment(found, beside.with_suffix(".experiment.png") if beside else None)
    if arguments.plot is not None:
        _draw(arguments.plot, lambda: plots.tune_figure(plots.tune_data(result, derived, plant, request),
                                                        arguments.plot))
    if arguments.output is None:
        sys.stdout.write(text)  # the summary is in its comments
        return 0
    try:
        changed = header.write_if_changed(arguments.output, text)
    except OSError as problem:
        return error(f"{arguments.output}: cannot write: {problem.strerror}")
    print(f"{'wrote' if changed else 'unchanged'} {arguments.output}")
    for line in lines:
        print(line)
    return 0


def _plot_experiment(found: object, path: Path | None) -> None:
    from avrpid.tune import experiment

    if path is None:
        return
    assert isinstance(found, experiment.Experiment)
    if experiment.plot(found, str(path)):
        print(f"wrote {path}", file=sys.stderr)
    else:
        print(f"avrpid: note: {NO_MATPLOTLIB}", file=sys.stderr)


def _draw(path: Path, draw) -> None:
    try:
        draw()
    except ImportError:
        print(f"avrpid: note: {NO_MATPLOTLIB}", file=sys.stderr)
        return
    print(f"wrote {path}", file=sys.stderr)


def margins(arguments: argparse.Namespace) -> int:
    try:
        check_output(arguments.plot, [("configuration", arguments.config), ("plant file", arguments.plant)],
                     "margins.png", "--plot")
        for name, value in (("--step", arguments.step), ("--load", arguments.load),
                            ("--duration", arguments.duration)):
            _positive_number(name, value)
        try:
            derived = design.derive(config.read_file(arguments.config), arguments.config.as_posix())
        except ConfigError as problem:
            raise InputError(arguments.config, problem) from None
        plant, _ = read_plant(arguments.plant)
        result = analysis.analyse(derived, plant, arguments.step, arguments.load, arguments.duration)
    except (InputError, design.UsageError) as problem:
        return error(str(problem))
    for warning in [*derived.warnings, *analysis.warnings(result)]:
        print(f"avrpid: warning: {arguments.config}: {warning}", file=sys.stderr)
    print(f"{arguments.config} on {arguments.plant}, T = {derived.config.gains.sample_period:g} s:")
    for line in analysis.summary(result):
        print(line)
    if arguments.plot is not None:
        _draw(arguments.plot, lambda: plots.margins_figure(plots.loop_data(result, derived, plant), arguments.plot))
    return 0


def _plant_text(lines: list[str], table: dict[str, float]) -> str:
    body = "".join(f"{key} = {float(value)!r}\n" for key, value in table.items())
    return "".join(f"# {line}\n" for line in lines) + "[plant]\ntype = \"fopdt\"\n" + body


def identify(arguments: argparse.Namespace) -> int:
    relay = arguments.kind == "relay"
    try:
        check_output(arguments.output, [("data file", arguments.data)], "plant.toml")
        check_output(arguments.plot, [("data file", arguments.data), ("plant file", arguments.output)], "fit.png",
                     "--plot")
        if not relay:
            for name, value in (("--amplitude", arguments.amplitude), ("--hysteresis", arguments.hysteresis)):
                if value is not None:
                    raise design.UsageError(f"{name}: only a relay record has it; remove it or use --kind relay")
        elif arguments.plot is not None:
            raise design.UsageError("--plot: only a step fit is drawn; remove it")
        _positive_number("--amplitude", arguments.amplitude)
        hysteresis = arguments.hysteresis or 0.0
        if hysteresis < 0:
            raise design.UsageError(f"--hysteresis: must be >= 0 counts (got {hysteresis:g})")
        try:
            data = config.read_file(arguments.data)
            line = identification.report_line(data) if relay else None
            if line is not None:
                for name, value in (("--amplitude", arguments.amplitude), ("--hysteresis", arguments.hysteresis)):
                    if value is not None:
                        raise design.UsageError(f"{name}: the device's report states it; remove {name}")
                result = identification.relay_report(line)
            elif relay:
                result = identification.relay(identification.parse_csv(data), arguments.amplitude, hysteresis,
                                              progress=sys.stderr)
            else:
                record = identification.parse_csv(data)
                fit = identification.fit_step(record, progress=sys.stderr)
        except ConfigError as problem:
            raise InputError(arguments.data, problem) from None
        origin = f"Identified by avrpid identify from {arguments.data.as_posix()} (SHA-256 {design.digest(data)})"
        if relay:
            ultimate = (f"Ku = {result.ultimate_gain:.6g}, Pu = {result.ultimate_period:.6g} s from "
                        f"{result.cycles} stable relay cycles (a = {result.amplitude:.4g}, d = "
                        f"{result.relay_amplitude:.4g}, H = {result.hysteresis:g} counts)")
            if result.gain is None:
                if arguments.output is not None:
                    raise design.UsageError(f"-o {arguments.output}: a relay symmetric about the resting level gives "
                                            "Ku and Pu but no plant gain, so no plant file; use an asymmetric relay, "
                                            "or the [pid.ziegler_nichols] table printed without -o")
                print(ultimate)
                print(f"[pid.ziegler_nichols]\ncontroller = \"PID\"\nkc = {result.ultimate_gain!r}\n"
                      f"pc = {result.ultimate_period!r}")
                return 0
            table = {"gain": result.gain, "time_constant": result.time_constant, "dead_time": result.dead_time}
            lines = [f"{origin}: asymmetric relay.", ultimate + ";",
                     "the FOPDT through that point with the relay's static gain (describing-function estimate)."]
        else:
            table = {"gain": fit.gain, "time_constant": fit.time_constant, "dead_time": fit.dead_time}
            lines = [f"{origin}: step response.",
                     f"Least-squares FOPDT over {len(record.time)} samples, RMS residual {fit.rms_residual:.4g} "
                     "counts;",
                     "started from the two-point method: K = {:.4g}, T = {:.4g} s, L = {:.4g} s.".format(*fit.start)]
        text = _plant_text(lines, table)
        plants.parse(text)  # what tune and margins will read
    except (InputError, design.UsageError) as problem:
        return error(str(problem))
    except ConfigError as problem:
        return error(f"{arguments.data}: the identified model is not a valid plant ({problem}); record a "
                     "longer or cleaner response")
    if arguments.output is None:
        sys.stdout.write(text)
    else:
        try:
            changed = header.write_if_changed(arguments.output, text)
        except OSError as problem:
            return error(f"{arguments.output}: cannot write: {problem.strerror}")
        print(f"{'wrote' if changed else 'unchanged'} {arguments.output}")
    if not relay:
        print(f"RMS residual {fit.rms_residual:.4g} counts", file=sys.stderr)
        plot = arguments.plot or (arguments.output.with_suffix(".png") if arguments.output else None)
        if plot is not None and not identification.plot_step(record, fit, str(plot)):
            print(f"avrpid: note: {NO_MATPLOTLIB}", file=sys.stderr)
        elif plot is not None:
            print(f"wrote {plot}", file=sys.stderr)
    return 0
