"""The generator as a user installs it: its own dependencies only, outside any checkout."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
import venv
from pathlib import Path

from avrpid.targets.paths import DEFAULT_CONFIG, REPO

GOLDEN = Path(__file__).parent / "golden" / "pid_config.h"


def test_the_generator_imports_neither_the_simulators_nor_cffi() -> None:
    probe = ("import sys, avrpid.gen.cli; "
             "print([name for name in sys.modules if name.startswith(('cffi', 'avrpid.sim', 'avrpid.targets', "
             "'avrpid.report', 'invoke'))])")
    loaded = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert loaded.strip() == "[]"


def test_pip_install_outside_the_checkout_gives_a_working_gen_with_jinja2_only(tmp_path: Path) -> None:
    environment = tmp_path / "venv"
    venv.create(environment, with_pip=True)
    python = environment / "bin" / "python"
    subprocess.run([python, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", str(REPO)],
                   cwd=tmp_path, check=True, capture_output=True)
    listed = subprocess.run([python, "-m", "pip", "list", "--format=json", "--disable-pip-version-check"],
                            capture_output=True, text=True, check=True).stdout
    installed = {package["name"].lower() for package in json.loads(listed)} - {"pip", "setuptools"}
    assert installed == {"avrpid", "jinja2", "markupsafe"}
    work = tmp_path / "project"
    work.mkdir()
    (work / "default.toml").write_bytes(DEFAULT_CONFIG.read_bytes())
    result = subprocess.run([environment / "bin" / "avrpid", "gen", "default.toml", "-o", "pid_config.h"],
                            cwd=work, capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    # The same header as the checkout's, but for the path it records.
    expected = GOLDEN.read_text().replace("firmware/config/default.toml", "default.toml")
    assert (work / "pid_config.h").read_text() == expected


#: Every document a newcomer reads for install commands, and the command line's own notes.
INSTALL_DOCUMENTS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")),
                     *sorted(path for path in (REPO / "examples").rglob("*") if path.is_file()),
                     *sorted((REPO / "firmware" / "arduino").glob("*")), REPO / "pyproject.toml",
                     *sorted((REPO / "codegen" / "avrpid").rglob("*.py"))]
_INSTALL = re.compile(r"(?:python3 -m )?pip3? install[^`\n\"&]*")
#: A command that works from a checkout: pip, with an optional -e, then the checkout with its extras.
_FROM_CHECKOUT = re.compile(r"^(?:python3 -m )?pip install (?:-e )?(?:'\.(?:\[([a-z,]+)\])?'|\.)$")


def _command(text: str) -> str:
    """The command without the prose around it: closing brackets and punctuation, a full stop after a quote."""
    command = text.strip().rstrip("),:;")
    return command[:-1] if command.endswith("'.") else command


def _install_lines() -> list[tuple[str, str]]:
    return [(path.relative_to(REPO).as_posix(), _command(match.group(0)))
            for path in INSTALL_DOCUMENTS for match in _INSTALL.finditer(path.read_text(encoding="utf-8"))]


def test_every_install_line_installs_from_the_checkout_with_extras_that_exist() -> None:
    extras = set(tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"])
    lines = _install_lines()
    assert len(lines) >= 5  # README's quick start and tuning, docs/tuning.md, docs/integration.md, the CLI's note
    wrong = []
    for where, line in lines:
        matched = _FROM_CHECKOUT.match(line)
        if matched is None or not set(filter(None, (matched.group(1) or "").split(","))) <= extras:
            wrong.append(f"{where}: {line}")
    assert wrong == []


def test_the_tune_install_line_gives_python_m_avrpid_with_its_commands(tmp_path: Path) -> None:
    """`python3 -m pip install '.[tune]'`, as the docs give it, into a fresh environment; the tuning's
    libraries and the build's setuptools come from this interpreter's site-packages, so no index is needed."""
    assert ("docs/tuning.md", "python3 -m pip install '.[tune]'") in _install_lines()
    environment = tmp_path / "venv"
    venv.create(environment, with_pip=True, system_site_packages=True)
    python = environment / "bin" / "python"
    # The environment's own setuptools is older than the build needs; without it the interpreter's serves.
    subprocess.run([python, "-m", "pip", "uninstall", "--quiet", "--yes", "setuptools"], check=True,
                   capture_output=True)
    subprocess.run([python, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--no-index",
                    "--no-build-isolation", f"{REPO}[tune]"], cwd=tmp_path, check=True,
                   capture_output=True)
    plant = tmp_path / "heater.toml"
    plant.write_bytes((REPO / "examples" / "plants" / "heater.toml").read_bytes())
    result = subprocess.run([python, "-m", "avrpid", "tune", "heater.toml", "--rule", "migo", "--controller", "PI",
                             "--sample-period", "0.5", "-o", "tuned.toml"], cwd=tmp_path, capture_output=True,
                            text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("wrote tuned.toml\nMs = 1.40")
    located = subprocess.run([python, "-c", "import avrpid; print(avrpid.__file__)"], capture_output=True, text=True,
                             check=True, cwd=tmp_path).stdout
    assert located.startswith(str(environment))
