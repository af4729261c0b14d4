"""The generator's commands, ``gen`` and ``check``: :func:`register` adds them to ``avrpid`` (avrpid.cli).

:func:`main` runs them alone, for builds that call the generator without the rest of the tooling.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from avrpid import __version__
from avrpid.gen import config, header
from avrpid.gen.generator import UsageError, derive, generate

__all__ = ["DOCS", "EXIT_BAD_INPUT", "UsageError", "derive", "generate", "main", "parser", "register"]

EXIT_BAD_INPUT = 2
DOCS = "docs/configuration.md"


def _report_errors(arguments: argparse.Namespace, action: Callable[[], int]) -> int:
    try:
        return action()
    except config.ConfigError as error:
        print(f"avrpid: error: {arguments.config}: {error}", file=sys.stderr)
    except UsageError as error:
        print(f"avrpid: error: {error}", file=sys.stderr)
    except OSError as error:
        print(f"avrpid: error: {arguments.output}: cannot write: {error.strerror}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _gen(arguments: argparse.Namespace) -> int:
    def action() -> int:
        changed = generate(arguments.config, arguments.output, arguments.allow_coarse)
        print(f"{'wrote' if changed else 'unchanged'} {arguments.output}")
        return 0

    return _report_errors(arguments, action)


def _check(arguments: argparse.Namespace) -> int:
    def action() -> int:
        derived, _ = derive(arguments.config, arguments.allow_coarse)
        print("\n\n".join(header.factor_table(item) for item in derived))
        return 0

    return _report_errors(arguments, action)


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``gen`` and ``check`` to an ``avrpid`` parser."""
    gen = commands.add_parser("gen", help="generate pid_config.h from a TOML configuration",
                              epilog=f"Configuration keys: {DOCS}.")
    gen.add_argument("config", type=Path, help="configuration file, e.g. firmware/config/default.toml")
    gen.add_argument("-o", "--output", type=Path, default=Path("pid_config.h"),
                     help="header to write (default: pid_config.h); its directory must exist")
    gen.add_argument("--allow-coarse", action="store_true",
                     help="accept factors more than 1 %% from their gains (a warning instead of an error)")
    gen.set_defaults(handler=_gen)
    check = commands.add_parser("check", help="validate a configuration and print its factors; writes nothing",
                                epilog=f"Configuration keys: {DOCS}.")
    check.add_argument("config", type=Path, help="configuration file")
    check.add_argument("--allow-coarse", action="store_true", help="as for gen")
    check.set_defaults(handler=_check, output=None)


def parser() -> argparse.ArgumentParser:
    """The generator's commands alone."""
    root = argparse.ArgumentParser(
        prog="avrpid", description="avrpid: fixed-point PID controller for 8-bit AVR, and its header generator",
        epilog=f"Every configuration key is documented in {DOCS}.")
    root.add_argument("--version", action="version", version=f"avrpid {__version__}")
    register(root.add_subparsers(dest="command", required=True))
    return root


def main(argv: Sequence[str] | None = None) -> int:
    arguments = parser().parse_args(argv)
    return arguments.handler(arguments)
