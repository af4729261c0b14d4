"""The self-contained HTML report: PIL plots, bounds, factors, size and cycle tables."""

from __future__ import annotations

import base64
from pathlib import Path

from avrpid import __version__
from avrpid.gen import factors, header
from avrpid.gen.config import load as load_config
from avrpid.report import plots, reports
from avrpid.report.pil_report import ScenarioResult
from avrpid.targets import avrbuild
from avrpid.targets.paths import DEFAULT_CONFIG, REPORTS

_environment = header.template_environment("avrpid.report", autoescape=True)
# A peer's table key names its function in Markdown backquotes; the page shows it plainly.
_environment.filters["peer_title"] = lambda name: name.replace("`", "")


def _encoded(path: Path) -> str:
    return base64.b64encode(path.read_bytes()).decode("ascii")


def build(results: list[ScenarioResult], cycle_rows: list[reports.CycleRow], size_rows: list[reports.SizeRow],
          demo_elf: Path) -> Path:
    """Write build/reports/index.html and the PNGs beside it; returns the page's path."""
    REPORTS.mkdir(parents=True, exist_ok=True)
    figures = [(result, _encoded(plots.scenario_figure(result, REPORTS / f"{result.scenario.name}.png")))
               for result in results]
    extra = [("Anti-windup after a long saturation: AVR221, conditional integration, back-calculation",
              _encoded(plots.anti_windup_figure(REPORTS / "anti_windup.png")))]
    sections = avrbuild.section_sizes(demo_elf)
    example_text = DEFAULT_CONFIG.read_text()
    example_header = header.render(factors.derive(load_config(DEFAULT_CONFIG)), example_text)
    page = _environment.get_template("report.html.j2").render(
        version=__version__,
        passed=all(result.passed for result in results),
        results=results,
        scenario_figures=figures,
        extra_figures=extra,
        cycle_rows=cycle_rows,
        size_rows=size_rows,
        peers=reports.PEERS,
        budget_cell=reports.budget_cell,
        bound_cell=reports.bound_cell,
        firmware_size=f"Demo firmware {demo_elf.name}: {sections.flash} bytes of flash "
                      f"(text {sections.text}, data {sections.data}), {sections.ram} bytes of static RAM.",
        example_config=example_text,
        example_header=example_header,
    )
    path = REPORTS / "index.html"
    header.write_if_changed(path, page, create_directory=True)
    return path
