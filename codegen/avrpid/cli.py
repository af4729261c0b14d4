"""The ``avrpid`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from . import __version__, config, factors, header

EXIT_BAD_INPUT = 2


def generate(config_path: Path, output: Path) -> bool:
    """Validate ``config_path`` and write the header to ``output``; True if the file changed.

    Raises config.ConfigError before anything is written. Warnings go to stderr.
    """
    parsed = config.load(config_path)
    derived = factors.derive(parsed)
    for warning in derived.warnings:
        print(f"avrpid: warning: {parsed.source}: {warning}", file=sys.stderr)
    text = header.render(derived, config_path.read_text(encoding="utf-8"))
    return header.write_if_changed(output, text)


def _gen(arguments: argparse.Namespace) -> int:
    try:
        changed = generate(arguments.config, arguments.output)
    except config.ConfigError as error:
        print(f"avrpid: error: {arguments.config}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as error:
        print(f"avrpid: error: {arguments.output}: cannot write: {error.strerror}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"{'wrote' if changed else 'unchanged'} {arguments.output}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="avrpid", description="avrpid fixed-point PID tooling")
    parser.add_argument("--version", action="version", version=f"avrpid {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    gen = commands.add_parser("gen", help="generate pid_config.h from a TOML configuration")
    gen.add_argument("config", type=Path, help="configuration file, e.g. firmware/config/default.toml")
    gen.add_argument("-o", "--output", type=Path, default=Path("pid_config.h"),
                     help="header to write (default: pid_config.h)")
    gen.set_defaults(handler=_gen)
    arguments = parser.parse_args(argv)
    return arguments.handler(arguments)


if __name__ == "__main__":
    sys.exit(main())
