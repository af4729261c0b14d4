"""The ``avrpid`` command line: the commands each package offers, under one parser.

The generator (avrpid.gen) offers ``gen`` and ``check``; the tuning (avrpid.tune) offers ``tune``,
``margins`` and ``identify``, and imports its numerical libraries only when one of them runs. Neither
package imports this module, so the generator stays free of the tuning's dependencies.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from avrpid import __version__
from avrpid.gen import cli as gen_cli
from avrpid.tune import commands as tune_commands

DOCS = "docs/README.md"


def parser() -> argparse.ArgumentParser:
    root = argparse.ArgumentParser(
        prog="avrpid", description="avrpid: fixed-point PID controller for 8-bit AVR, its header generator and "
                                   "its tuning tools",
        epilog=f"Configuration keys: {gen_cli.DOCS}; tuning: {tune_commands.DOCS}; every document: {DOCS}.")
    root.add_argument("--version", action="version", version=f"avrpid {__version__}")
    commands = root.add_subparsers(dest="command", required=True)
    gen_cli.register(commands)
    tune_commands.register(commands)
    return root


def main(argv: Sequence[str] | None = None) -> int:
    arguments = parser().parse_args(argv)
    return arguments.handler(arguments)


if __name__ == "__main__":
    sys.exit(main())
