"""The generator as a library: validate a configuration file and write its header, or nothing."""

from __future__ import annotations

import sys
from pathlib import Path

from avrpid.gen import config, factors, header


class UsageError(ValueError):
    """A command-line problem (not the configuration's): the message names the argument and the fix."""


def derive(config_path: Path, allow_coarse: bool = False) -> tuple[list[factors.Derived], str]:
    """Read and validate ``config_path``: each controller's derived values and the file's text.

    Warnings go to stderr.
    """
    text = config.read_file(config_path)
    derived = factors.derive_all(config.parse_controllers(text, config_path.as_posix()), allow_coarse)
    header.controllers_of(derived)  # refuses more layouts than a header holds
    for warning in (warning for item in derived for warning in item.warnings):
        print(f"avrpid: warning: {config_path}: {warning}", file=sys.stderr)
    return derived, text


def same_file(first: Path, second: Path) -> bool:
    try:
        return first.resolve() == second.resolve() or (second.exists() and first.samefile(second))
    except OSError:
        return False


def generate(config_path: Path, output: Path, allow_coarse: bool = False) -> bool:
    """Validate ``config_path`` and write the header to ``output``; True if the file changed.

    Raises config.ConfigError or UsageError before anything is written.
    """
    if same_file(config_path, output):
        raise UsageError(f"-o {output}: is the configuration itself; write the header to another file, "
                         "e.g. -o pid_config.h")
    if not output.parent.is_dir():
        raise UsageError(f"-o {output}: directory {output.parent} does not exist; create it first")
    derived, text = derive(config_path, allow_coarse)
    return header.write_if_changed(output, header.render(derived, text))
