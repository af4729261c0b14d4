"""The documentation: generated numbers equal the measurements, links resolve, the README stays a front door."""

from __future__ import annotations

import dataclasses
import difflib
import json
import re
import subprocess
from pathlib import Path

import pytest

from avrpid.report import docs
from avrpid.targets.paths import REPO, REPORTS

README = REPO / "README.md"
DOCUMENTS = [README, *sorted((REPO / "docs").glob("*.md"))]
README_MAX_LINES = 150

_FENCE = re.compile(r"^```.*?^```[ \t]*$", re.MULTILINE | re.DOTALL)
_INLINE_LINK = re.compile(r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_REFERENCE_LINK = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", re.MULTILINE)
_HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.MULTILINE)


def _differences(committed: str, generated: str, name: str) -> str:
    diff = difflib.unified_diff(committed.splitlines(), generated.splitlines(), f"{name} (committed)",
                                f"{name} (measured now)", lineterm="", n=1)
    return "\n".join(list(diff)[:40])


@pytest.mark.simavr
def test_performance_page_and_readme_table_equal_what_is_measured_now() -> None:
    """simavr's counts are deterministic, so the committed numbers must be exactly today's."""
    docs.measure(progress=None)
    generated = docs.render()
    committed_page = docs.PERFORMANCE.read_text(encoding="utf-8")
    committed_block = docs.headline_block(README.read_text(encoding="utf-8"))
    advice = "the measurements changed: run `invoke docs` and commit docs/performance.md and README.md\n"
    assert committed_page == generated.performance, advice + _differences(
        committed_page, generated.performance, "docs/performance.md")
    assert committed_block == generated.headline.rstrip("\n") + "\n", advice + _differences(
        committed_block, generated.headline, "README.md")
    # Wall-clock figures stay out: a PIL run at another speed gives the same documents.
    measured = docs.load()
    slower = [{**entry, "realtime_factor": entry["realtime_factor"] / 7} for entry in measured.pil]
    assert docs.render(dataclasses.replace(measured, pil=slower)) == generated
    assert json.loads((REPORTS / "pil.json").read_text())  # rendered from the JSON the tasks write


def test_the_headline_block_is_replaced_between_its_markers_only() -> None:
    text = f"# title\n\nbefore\n{docs.BEGIN}\nold\nlines\n{docs.END}\nafter\n"
    spliced = docs.splice(text, "new table\n")
    assert spliced == f"# title\n\nbefore\n{docs.BEGIN}\nnew table\n{docs.END}\nafter\n"
    assert docs.headline_block(spliced) == "new table\n"
    assert docs.splice(spliced, "new table") == spliced
    with pytest.raises(docs.MissingMeasurements):
        docs.splice("no markers\n", "table\n")


def test_a_partial_pil_run_is_not_rendered(tmp_path: Path) -> None:
    (tmp_path / "cycles.json").write_text("[]")
    (tmp_path / "size.json").write_text("[]")
    (tmp_path / "floor.json").write_text("[]")
    (tmp_path / "footprint.json").write_text("[]")
    (tmp_path / "pil.json").write_text(json.dumps([{"scenario": "overrun", "checks": []}]))
    with pytest.raises(docs.MissingMeasurements, match="invoke docs"):
        docs.load(tmp_path)


def _quick_start_commands(readme: str) -> list[str]:
    section = re.search(r"^## Quick start\s*$(.*?)(?=^## |\Z)", readme, re.MULTILINE | re.DOTALL)
    assert section, "README.md has no '## Quick start' section"
    blocks = re.findall(r"^```(?:sh|bash|console)?\s*$(.*?)^```", section.group(1), re.MULTILINE | re.DOTALL)
    assert len(blocks) == 1, "the quick start is one shell block"
    lines = [line.strip() for line in blocks[0].splitlines() if line.strip()]
    assert len(lines) == 2, f"the quick start is two commands, not {lines}"
    return [command.strip() for line in lines for command in line.split("&&")]


def _ci_commands() -> list[str]:
    commands = []
    for line in (REPO / ".ci" / "run").read_text().splitlines():
        line = line.strip()
        if not line or line.startswith(("#", "set ", "cd ", "if ")):
            continue
        # The CI's own quietness flags are not part of the command a reader types.
        commands.append(" ".join(word for word in line.split()
                                 if word not in ("--quiet", "--disable-pip-version-check")))
    return commands


def test_readme_is_a_short_front_door_whose_quick_start_is_what_ci_runs() -> None:
    readme = README.read_text(encoding="utf-8")
    assert len(readme.splitlines()) <= README_MAX_LINES
    assert _quick_start_commands(readme) == _ci_commands()
    assert _ci_commands() == ["python3 -m pip install -e '.[dev]'", "invoke setup build", "invoke test"]


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]|\[([^\]]*)\]\([^)]*\)", r"\1", heading).lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _links(document: Path) -> list[str]:
    text = _FENCE.sub("", document.read_text(encoding="utf-8"))
    return _INLINE_LINK.findall(text) + _REFERENCE_LINK.findall(text)


@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda path: path.relative_to(REPO).as_posix())
def test_every_relative_link_points_to_a_file_in_the_repository(document: Path) -> None:
    broken = []
    for link in _links(document):
        if re.match(r"^[a-z][a-z0-9+.-]*:", link, re.IGNORECASE):
            continue  # https:, mailto: and the like
        target, _, fragment = link.partition("#")
        path = (document.parent / target).resolve() if target else document
        if not path.is_relative_to(REPO) or path.is_relative_to(REPO / "build"):
            broken.append(f"{link}: outside the repository's sources")
        elif not path.exists():
            broken.append(f"{link}: no such file")
        elif fragment and path.suffix == ".md":
            anchors = {_slug(heading) for heading in _HEADING.findall(_FENCE.sub("", path.read_text()))}
            if fragment not in anchors:
                broken.append(f"{link}: no heading #{fragment} in {path.relative_to(REPO)}")
    assert broken == []


def test_the_header_page_quotes_the_golden_header() -> None:
    """Every #define docs/header.md shows is one the generator writes for the example (spacing aside)."""
    def words(line: str) -> str:
        return " ".join(line.split())

    golden = {words(line) for line in (REPO / "host_tests" / "golden" / "pid_config.h").read_text().splitlines()}
    quoted = [line for block in _FENCE.findall((REPO / "docs" / "header.md").read_text())
              for line in block.splitlines() if line.startswith("#define ")]
    assert quoted
    assert [line for line in quoted if words(line) not in golden] == [], \
        "docs/header.md quotes lines the generator no longer writes: quote host_tests/golden/pid_config.h"


#: Words from the way the work was organised, not from the product; the character class keeps this
#: file from matching itself.
_PROCESS_WORDS = (re.compile(r"\bissues?\s*#?\d", re.IGNORECASE), re.compile(r"\bANCHOR[S]\b"))


def test_no_tracked_file_refers_to_the_process_instead_of_the_product() -> None:
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, text=True, check=True)
    found = []
    for name in filter(None, listed.stdout.split("\0")):
        path = REPO / name
        try:
            text = path.read_text(encoding="utf-8")
        except (FileNotFoundError, IsADirectoryError, UnicodeDecodeError):
            continue  # deleted in the working tree, a submodule, or binary
        for number, line in enumerate(text.splitlines(), 1):
            if any(pattern.search(line) for pattern in _PROCESS_WORDS):
                found.append(f"{name}:{number}: {line.strip()}")
    assert found == [], "\n".join(found)
