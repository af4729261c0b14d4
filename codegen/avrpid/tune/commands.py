"""The tuning subcommands of ``avrpid``: registered cheaply, their modules imported only when one runs."""

from __future__ import annotations

import argparse
from pathlib import Path

DOCS = "docs/tuning.md"
RULES = ("zn-table", "tyreus-luyben", "amigo", "simc", "lambda", "migo")
CONTROLLERS = ("P", "PI", "PD", "PID")


def _tune(arguments: argparse.Namespace) -> int:
    from avrpid.tune import cli

    return cli.tune(arguments)


def _margins(arguments: argparse.Namespace) -> int:
    from avrpid.tune import cli

    return cli.margins(arguments)


def _identify(arguments: argparse.Namespace) -> int:
    from avrpid.tune import cli

    return cli.identify(arguments)


def _responses(command: argparse.ArgumentParser) -> None:
    command.add_argument("--step", type=float, default=100.0,
                         help="setpoint step of the predicted response, counts (default 100)")
    command.add_argument("--load", type=float, default=100.0,
                         help="load step added to the plant input for the predicted load response, counts "
                              "(default 100)")


def register(commands: argparse._SubParsersAction) -> None:
    """Add the tuning subcommands to the ``avrpid`` parser."""
    tune = commands.add_parser(
        "tune", help="tune gains for a plant file by a rule and write a configuration",
        description="Tune the controller for a plant model by a published rule and write a configuration that "
                    "avrpid gen accepts; prints the margins of the quantised loop.",
        epilog=f"Rules, formulas and the plant-file format: {DOCS}.")
    tune.add_argument("plant", type=Path, help="plant file (TOML), e.g. examples/plants/heater.toml")
    tune.add_argument("--rule", required=True, choices=RULES, help="tuning rule")
    tune.add_argument("--sample-period", required=True, type=float, metavar="T",
                      help="the controller's sample period in seconds")
    tune.add_argument("--controller", default="PID", choices=CONTROLLERS, help="controller type (default PID)")
    tune.add_argument("--base", type=Path, metavar="CONFIG.toml",
                      help="configuration whose [input], [output], [anti_windup] and [target] tables to keep")
    tune.add_argument("--tau-c", type=float, metavar="SECONDS",
                      help="simc: the closed-loop time constant (default: the model's dead time)")
    tune.add_argument("--lambda", dest="closed_loop_time", type=float, metavar="SECONDS",
                      help="lambda: the closed-loop time constant λ (default: three times the model's dead time)")
    tune.add_argument("--ms", type=float, metavar="MS",
                      help="migo: the largest maximum sensitivity allowed (default 1.4)")
    tune.add_argument("--experiment", action="store_true",
                      help="zn-table, tyreus-luyben: find Kc and Pc by AVR221's experiment (P only, gain raised to "
                           "sustained oscillation) on the model with pid.c in the loop, instead of analytically")
    tune.add_argument("--plot", type=Path, metavar="FILE.png",
                      help="draw the predicted responses, |S| of the sampled loop and the plant beside the model "
                           "the rule read (needs matplotlib); with --experiment the trial runs go beside it as "
                           ".experiment.png (without --plot: beside -o)")
    tune.add_argument("-o", "--output", type=Path, metavar="CONFIG.toml",
                      help="configuration to write (default: print it); its directory must exist")
    _responses(tune)
    tune.set_defaults(handler=_tune)

    margins = commands.add_parser(
        "margins", help="margins and predicted responses of a configuration on a plant",
        description="Ms, gain and phase margin, and predicted step and load responses of the sampled loop with "
                    "the generated header's quantised factors.",
        epilog=f"See {DOCS}.")
    margins.add_argument("config", type=Path, help="controller configuration (TOML)")
    margins.add_argument("plant", type=Path, help="plant file (TOML)")
    margins.add_argument("--duration", type=float, metavar="SECONDS",
                         help="length of the predicted responses (default: until the slowest mode has decayed)")
    margins.add_argument("--plot", type=Path, metavar="FILE.png",
                         help="draw the predicted responses and |S| of the sampled loop (needs matplotlib)")
    _responses(margins)
    margins.set_defaults(handler=_margins)

    identify = commands.add_parser(
        "identify", help="identify a plant file from a recorded step response or relay experiment",
        description="Fit a plant model to recorded data: a CSV with a header row naming time (s), output "
                    "(counts) and measurement (counts).",
        epilog=f"Methods and their accuracy: {DOCS}.")
    identify.add_argument("data", type=Path, help="recorded data (CSV), or for a relay a serial log holding the "
                                                  "device's AT1 report line")
    identify.add_argument("--kind", required=True, choices=("step", "relay"),
                          help="step: one output step, FOPDT by least squares; relay: relay feedback, Ku and Pu "
                               "(and an FOPDT from an asymmetric relay's CSV)")
    identify.add_argument("--amplitude", type=float, metavar="D",
                          help="relay: the relay amplitude d in output counts (default: half the output's "
                               "peak-to-peak)")
    identify.add_argument("--hysteresis", type=float, metavar="H",
                          help="relay: the relay's hysteresis in measurement counts (default 0)")
    identify.add_argument("--plot", type=Path, metavar="FILE.png",
                          help="step: where to draw the fit over the data (default: beside -o, as .png; needs "
                               "matplotlib)")
    identify.add_argument("-o", "--output", type=Path, metavar="PLANT.toml",
                          help="plant file to write (default: print it)")
    identify.set_defaults(handler=_identify)
