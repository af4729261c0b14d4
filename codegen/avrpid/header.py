"""Render pid_config.h from derived values, and write it safely.

:func:`render` only builds a string; :func:`write_if_changed` is the one
function that touches the file system.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import jinja2

from . import API_VERSION, __version__
from .factors import Derived, Factor
from .model import SCALING_FACTOR


@dataclass(frozen=True)
class Macro:
    name: str
    value: str
    comment: str


@dataclass(frozen=True)
class Section:
    title: str
    lines: tuple[str, ...]


def _quantisation(factor: Factor, physical: str) -> str:
    quantised = factor.value / SCALING_FACTOR
    exact = factor.exact / SCALING_FACTOR
    if factor.value == factor.exact:
        return f"{physical} = {exact:.6g}, exact"
    return f"{physical} = {exact:.6g} -> {quantised:.6g} ({100 * factor.relative_error:+.3f} %)"


def _sections(derived: Derived) -> list[tuple[str, list[Macro]]]:
    config = derived.config
    period = config.gains.sample_period
    p, i, d = derived.factors
    timer = derived.timer
    return [
        ("Sample period", [
            Macro("PID_SAMPLE_PERIOD_US", f"{round(period * 1e6)}UL", f"T = {period:g} s"),
        ]),
        ("Factors: gain x PID_SCALING_FACTOR, rounded to nearest", [
            Macro("PID_SCALING_FACTOR", str(SCALING_FACTOR), "factor resolution 1/128"),
            Macro("PID_P_FACTOR", str(p.value), _quantisation(p, "Kp")),
            Macro("PID_I_FACTOR", str(i.value), _quantisation(i, "Ki*T = Kp*T/Ti")),
            Macro("PID_D_FACTOR", str(d.value), _quantisation(d, "Kd/T = Kp*Td/T")),
        ]),
        ("Limits", [
            Macro("PID_OUTPUT_MIN", str(config.output_min), "lowest controller output"),
            Macro("PID_OUTPUT_MAX", str(config.output_max), "highest controller output"),
            Macro("PID_MAX_I_TERM", f"{derived.max_i_term}L",
                  f"|integral| <= {derived.max_i_term // SCALING_FACTOR} output units x 128"),
            Macro("PID_MAX_SUM_ERROR", f"{derived.max_sum_error}L",
                  "AVR221 maxSumError = PID_MAX_I_TERM / PID_I_FACTOR" if i.value
                  else "no integral action"),
        ]),
        (f"Demo app timing: Timer0 CTC on {config.mcu} at f_cpu = {config.f_cpu} Hz", [
            Macro("PID_F_CPU", f"{config.f_cpu}UL", "CPU clock the timing below assumes"),
            Macro("PID_DEMO_TIMER0_PRESCALER", str(timer.prescaler), "clock divider"),
            Macro("PID_DEMO_TIMER0_COMPARE", str(timer.compare), f"OCR0A: {timer.compare + 1} counts"),
            Macro("PID_DEMO_INTERRUPTS_PER_SAMPLE", f"{timer.interrupts_per_sample}U",
                  f"achieved T = {timer.achieved_period:.9g} s "
                  f"({100 * timer.relative_error(period):+.4f} %)"),
        ]),
    ]


def _aligned(sections: list[tuple[str, list[Macro]]]) -> list[Section]:
    """Every macro line of the header, in columns aligned across the whole file."""
    macros = [macro for _, group in sections for macro in group]
    name_width = max(len(macro.name) for macro in macros)
    value_width = max(len(macro.value) for macro in macros)
    return [
        Section(title, tuple(
            f"#define {macro.name:<{name_width}} {macro.value:<{value_width}} /* {macro.comment} */"
            for macro in group
        ))
        for title, group in sections
    ]


_environment = jinja2.Environment(
    loader=jinja2.PackageLoader("avrpid", "templates"),
    undefined=jinja2.StrictUndefined,
    trim_blocks=True,
    lstrip_blocks=True,
    keep_trailing_newline=True,
    autoescape=False,
)


def render(derived: Derived, source_text: str) -> str:
    """The complete pid_config.h; the same inputs always give the same bytes."""
    return _environment.get_template("pid_config.h.j2").render(
        version=__version__,
        api_version=API_VERSION,
        source=derived.config.source,
        source_digest=hashlib.sha256(source_text.encode("utf-8")).hexdigest(),
        gains_origin=derived.config.gains_origin,
        sections=_aligned(_sections(derived)),
    )


def write_if_changed(path: Path, text: str) -> bool:
    """Atomically replace ``path`` with ``text`` unless it already holds it; True if written."""
    data = text.encode("utf-8")
    try:
        if path.read_bytes() == data:
            return False
    except FileNotFoundError:
        pass
    path.parent.mkdir(parents=True, exist_ok=True)
    # Same directory, so os.replace is a rename on one file system: readers see old or new, never half.
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        # mkstemp creates the file 0600; give it the mode an ordinary write would, under the umask.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        with os.fdopen(descriptor, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise
    return True
