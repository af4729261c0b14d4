"""Render pid_config.h from derived values, and write it safely.

:func:`render` only builds a string; :func:`write_if_changed` is the one
function that touches the file system.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import jinja2

from avrpid import API_VERSION, __version__
from avrpid.gen import macros
from avrpid.gen.config import ConfigError
from avrpid.gen.factors import Derived, Factor
from avrpid.model import INTEGRAL_SHIFT_DOWN_MAX, SUM_SHIFT_MAX, TERM_SHIFT_MAX, Layout, Scaling


@dataclass(frozen=True)
class Macro:
    name: str
    value: str
    comment: str


@dataclass(frozen=True)
class Section:
    title: str
    lines: tuple[str, ...]


#: Distinct layouts one header may hold: pid.c compiles its bodies once for each.
MAX_LAYOUTS = 4

_FACTOR_MACROS = {
    "P": ("PID_P_FACTOR", "Kp"),
    "I": ("PID_I_FACTOR", "Ki*T = Kp*T/Ti"),
    "D": ("PID_D_FACTOR", "Kd/T = Kp*Td/T"),
    "Pb": ("PID_P_SETPOINT_FACTOR", "b*Kp"),
    "Dc": ("PID_D_SETPOINT_FACTOR", "c*Kd/T"),
    "filter": ("PID_FILTER_FACTOR", "T/(T + Td/N)"),
    "tracking": ("PID_TRACKING_FACTOR", "T/Tt"),
}


def _quantisation(factor: Factor, physical: str) -> str:
    scale = f"x 2^{factor.shift}"
    if factor.value == factor.exact:
        return f"{physical} = {factor.physical:.6g} {scale}, exact"
    return (f"{physical} = {factor.physical:.6g} {scale} -> {factor.quantised:.6g} "
            f"({100 * factor.relative_error:+.3f} %, {factor.value.bit_length()} bits)")


_LAYOUT_COMMENTS: dict[str, Callable[[Layout], str]] = {
    "PID_SUM_SHIFT": lambda layout: f"the sum of the terms is in 1/{1 << layout.sum_shift} output counts"
                                    + (" (AVR221's 128)" if layout.sum_shift == 7 else ""),
    "PID_P_SHIFT_DOWN": lambda layout: "bits the P product is shifted down into the sum",
    "PID_D_SHIFT_DOWN": lambda layout: "bits the D product is shifted down into the sum",
    "PID_INTEGRAL_SHIFT_DOWN": lambda layout: f"integral in 1/{1 << layout.integral_shift} output counts",
    "PID_WIDE_INTEGRAL": lambda layout: "64-bit integral, its limits in the sum's units" if layout.wide_integral
                                        else "32-bit integral",
    "PID_INTEGRAL_ACTION": lambda layout: "integral action" if layout.integral_action
                                          else "no integral action: I is not compiled",
    "PID_DERIVATIVE_ACTION": lambda layout: "derivative action" if layout.derivative_action
                                            else "no derivative action: D is not compiled",
    "PID_REVERSE_ACTING": lambda layout: "more output lowers the measurement" if layout.reverse
                                         else "more output raises the measurement",
    "PID_SETPOINT_WEIGHT_P": lambda layout: {"one": "b = 1", "zero": "b = 0, proportional on measurement",
                                             "fraction": "0 < b < 1"}[layout.setpoint_weight_p],
    "PID_SETPOINT_WEIGHT_D": lambda layout: {"one": "c = 1", "zero": "c = 0, derivative on measurement",
                                             "fraction": "0 < c < 1"}[layout.setpoint_weight_d],
    "PID_DERIVATIVE_FILTER": lambda layout: "first-order filter, Td/N" if layout.derivative_filter else "off",
    "PID_ANTI_WINDUP": lambda layout: "back-calculation" if layout.back_calculation
                                      else "conditional integration, integral within its limits",
    "PID_FIXED_SCALING": lambda layout: "the shifts above are compiled in" if layout.fixed_scaling
                                        else "each controller's scaling is in its parameters",
}


@dataclass(frozen=True)
class Controller:
    """One controller of the header: its derived values, its layout's index, and its C names."""

    derived: Derived
    layout_index: int

    @property
    def name(self) -> str:
        return self.derived.config.name

    @property
    def macro_prefix(self) -> str:
        """PID_ for the one controller of a plain file, PID_NAME_ for [controller.NAME]."""
        return f"PID_{self.name.upper()}_" if self.name else "PID_"

    @property
    def function_prefix(self) -> str:
        return f"pid_{self.name}_" if self.name else "pid_"

    @property
    def title(self) -> str:
        return f"Controller {self.name}" if self.name else "Controller"


def run_time_layout(layout: Layout) -> Layout:
    """``layout`` with its scaling each controller's: its shifts are then only the default of its first
    controller (what a parameter set without a scaling of its own gets)."""
    return replace(layout, fixed_scaling=False)


def controllers_of(derived: Sequence[Derived]) -> tuple[list[Layout], list[Controller]]:
    """The distinct layouts in order of first use, and each controller with its layout's index.

    A controller whose layout has its scaling fixed (the generator fixes it where the assembly kernel runs
    it, and where no other controller has the same features with another scaling) keeps it; the others'
    scaling is run-time data, so controllers with the same features share one layout whatever their
    gains. Where the fixed scalings would need more layouts than a header holds, the later controllers of
    a feature set share its run-time layout instead.
    """
    def assign(fixed_limit: int) -> tuple[list[Layout], list[int]]:
        layouts: list[Layout] = []
        indices: list[int] = []
        for item in derived:
            layout = item.layout
            fixed = [known for known in layouts if known.fixed_scaling]
            if layout.fixed_scaling and (layout in fixed or len(fixed) < fixed_limit):
                if layout not in layouts:
                    layouts.append(layout)
                indices.append(layouts.index(layout))
                continue
            shared = next((index for index, known in enumerate(layouts)
                           if not known.fixed_scaling and known.features == layout.features), None)
            if shared is None:
                layouts.append(run_time_layout(layout))
                shared = len(layouts) - 1
            indices.append(shared)
        return layouts, indices

    fixed_limit = MAX_LAYOUTS
    layouts, indices = assign(fixed_limit)
    while len(layouts) > MAX_LAYOUTS and fixed_limit > 0:
        fixed_limit -= 1
        layouts, indices = assign(fixed_limit)
    if len(layouts) > MAX_LAYOUTS:
        raise ConfigError("controller", f"the controllers need {len(layouts)} different layouts (features) and "
                          f"one header holds at most {MAX_LAYOUTS}; give controllers the same features, or split "
                          "them over two headers built into different firmwares")
    return layouts, [Controller(item, index) for item, index in zip(derived, indices)]


#: The layout macros that give its scaling: where it is not fixed, the first controller's default.
_SCALING_MACROS = ("PID_SUM_SHIFT", "PID_P_SHIFT_DOWN", "PID_D_SHIFT_DOWN", "PID_INTEGRAL_SHIFT_DOWN")


def _layout_comment(macro: macros.LayoutMacro, layout: Layout) -> str:
    comment = _LAYOUT_COMMENTS[macro.name](layout)
    if macro.name in _SCALING_MACROS and not layout.fixed_scaling:
        return f"{comment}: the first controller's; each has its own in its parameters"
    return comment


def _layout_sections(layouts: list[Layout], controllers: list[Controller]) -> list[tuple[str, list[Macro]]]:
    sections = []
    for index, layout in enumerate(layouts):
        users = [controller.name for controller in controllers if controller.layout_index == index]
        title = f"Layout {index}: scaling and structure" + (f", used by {', '.join(users)}" if any(users) else "")
        sections.append((title, [Macro(macro.name_for(index), macro.token(layout), _layout_comment(macro, layout))
                                 for macro in macros.LAYOUT_MACROS]))
    sections.append(("Layouts: controllers with the same layout share its code", [
        Macro("PID_LAYOUT_COUNT", str(len(layouts)), "layouts above"),
        Macro("PID_CONTROLLER_COUNT", str(len(controllers)), "controllers below")]))
    return sections


def _controller_macros(controller: Controller) -> list[Macro]:
    derived, prefix = controller.derived, controller.macro_prefix
    config, structure = derived.config, derived.config.structure
    period = config.gains.sample_period
    integral_low, integral_high = derived.integral_range
    limit_low, limit_high = derived.integral_limits
    units = ", in the sum's units (64-bit integral)" if derived.layout.wide_integral else ""
    notes = {"Pb": f", b = {structure.setpoint_weight_p:g}", "Dc": f", c = {structure.setpoint_weight_d:g}",
             "filter": f", N = {structure.filter_ratio:g}" if structure.filter_ratio else "",
             "tracking": f", Tt = {structure.tracking_time:.6g} s" if structure.tracking_time else ""}
    return [
        Macro(f"{prefix}LAYOUT", str(controller.layout_index), "its layout: PID_L<k>_* above"),
        Macro(f"{prefix}SAMPLE_PERIOD_US", f"{round(period * 1e6)}UL", f"T = {period:g} s"),
        *(Macro(prefix + _FACTOR_MACROS[factor.name][0][4:], str(factor.value),
                _quantisation(factor, _FACTOR_MACROS[factor.name][1]) + notes.get(factor.name, ""))
          for factor in derived.factors),
        Macro(f"{prefix}OUTPUT_MIN", str(config.output_min), "lowest controller output"),
        Macro(f"{prefix}OUTPUT_MAX", str(config.output_max), "highest controller output"),
        Macro(f"{prefix}INTEGRAL_MIN", f"{integral_low}L", f"integral >= {limit_low} output counts{units}"),
        Macro(f"{prefix}INTEGRAL_MAX", f"{integral_high}L", f"integral <= {limit_high} output counts{units}"),
        Macro(f"{prefix}SCALING_INIT", scaling_initialiser(derived.layout.scaling),
              "sum, P, D and integral shifts: " + _scaling_note(derived.layout)),
        Macro(f"{prefix}MAX_SUM_ERROR", f"{derived.max_sum_error}{'L' if derived.max_sum_error < 1 << 31 else 'LL'}",
              "AVR221 maxSumError: integral limit / I factor" if derived.params.i_factor else "no integral action"),
    ]


#: pid_params_t's optional fields in their order, each with the factor that fills it.
OPTIONAL_PARAMS = (("p_setpoint_factor", "Pb"), ("d_setpoint_factor", "Dc"), ("filter_factor", "filter"),
                   ("tracking_factor", "tracking"))


def optional_fields(layouts: Sequence[Layout]) -> list[str]:
    """pid_params_t's optional fields that a header with these layouts has (pid.h's PID_HAS_*)."""
    uses = {"p_setpoint_factor": lambda layout: layout.setpoint_weight_p == "fraction",
            "d_setpoint_factor": lambda layout: layout.setpoint_weight_d == "fraction",
            "filter_factor": lambda layout: layout.derivative_filter,
            "tracking_factor": lambda layout: layout.back_calculation}
    return [name for name, _ in OPTIONAL_PARAMS if any(uses[name](layout) for layout in layouts)]


def scaling_initialiser(scaling: Scaling) -> str:
    """pid_scaling_t's braces."""
    return (f"{{ {scaling.sum_shift}, {scaling.p_shift_down}, {scaling.d_shift_down}, "
            f"{scaling.integral_shift_down} }}")


def _scaling_note(layout: Layout) -> str:
    return f"sum in 1/{1 << layout.sum_shift}, integral in 1/{1 << layout.integral_shift} output counts"


def params_initialiser(controller: Controller, layouts: Sequence[Layout]) -> str:
    """The controller's PARAMS_INIT braces, in pid_params_t's field order (0 for fields only others use)."""
    prefix = controller.macro_prefix
    names = [f"{prefix}{name}" for name in ("P_FACTOR", "I_FACTOR", "D_FACTOR", "OUTPUT_MIN", "OUTPUT_MAX",
                                             "INTEGRAL_MIN", "INTEGRAL_MAX")]
    present = {factor.name for factor in controller.derived.factors}
    fields = set(optional_fields(layouts))
    names += [prefix + _FACTOR_MACROS[factor][0][4:] if factor in present else "0"
              for name, factor in OPTIONAL_PARAMS if name in fields]
    return "{ " + ", ".join([*names, f"{prefix}SCALING_INIT"]) + " }"


#: The functions that exist once per layout, pid_<name>_l<k>() (pid.h's PID_DECLARE_LAYOUT_FUNCTIONS).
LAYOUT_FUNCTIONS = ("init", "step", "set_params", "set_manual", "params_from_gains")


def _functions(controller: Controller) -> list[tuple[str, str]]:
    """(name, what it stands for): the controller's functions, by the layout's or the shared ones."""
    prefix, index = controller.function_prefix, controller.layout_index
    names = [(f"{prefix}{action}", f"pid_{action}_l{index}") for action in LAYOUT_FUNCTIONS]
    if controller.name:
        names += [(f"{prefix}{action}", f"pid_{action}") for action in ("set_automatic", "reset_integrator")]
    return names


def _checks(controller: Controller) -> list[tuple[str, str]]:
    """(condition, message): hand edits of the controller's macros that the generator would have refused."""
    p, layout = controller.macro_prefix, f"PID_L{controller.layout_index}_"
    fix = "change the config and run avrpid gen"
    checks = [
        (" || ".join(f"{p}{term}_FACTOR < 0 || {p}{term}_FACTOR > PID_FACTOR_MAX" for term in "PID"),
         f"{p}P/I/D_FACTOR must be 0..32767: {fix}"),
        (f"{p}OUTPUT_MIN >= {p}OUTPUT_MAX || {p}OUTPUT_MIN < -32768 || {p}OUTPUT_MAX > 32767",
         f"{p}OUTPUT_MIN must be below {p}OUTPUT_MAX, both int16: fix [output] min/max and run avrpid gen"),
        (f"{p}INTEGRAL_MIN > {p}INTEGRAL_MAX || {p}INTEGRAL_MIN < -PID_INTEGRAL_LIMIT || "
         f"{p}INTEGRAL_MAX > PID_INTEGRAL_LIMIT",
         f"{p}INTEGRAL_MIN/MAX must be ordered and within PID_INTEGRAL_LIMIT: fix [output] and run avrpid gen"),
        (f"{layout}INTEGRAL_ACTION == 0 && {p}I_FACTOR != 0",
         f"{p}I_FACTOR must be 0 without {layout}INTEGRAL_ACTION: {fix}"),
        (f"{layout}DERIVATIVE_ACTION == 0 && {p}D_FACTOR != 0",
         f"{p}D_FACTOR must be 0 without {layout}DERIVATIVE_ACTION: {fix}"),
    ]
    checks += [(f"{p}{name} < 0 || {p}{name} > PID_UNIT_FRACTION_MAX", f"{p}{name} is out of range: {fix}")
               for name in (_FACTOR_MACROS[factor.name][0][4:] for factor in controller.derived.factors)
               if name in ("FILTER_FACTOR", "TRACKING_FACTOR")]
    return checks


def _layout_checks(index: int) -> tuple[str, str]:
    l = f"PID_L{index}_"  # noqa: E741 - a layout's macro prefix
    shifts = " || ".join(f"{l}{name} < 0 || {l}{name} > {maximum}"
                         for name, maximum in (("P_SHIFT_DOWN", TERM_SHIFT_MAX), ("D_SHIFT_DOWN", TERM_SHIFT_MAX),
                                               ("INTEGRAL_SHIFT_DOWN", INTEGRAL_SHIFT_DOWN_MAX)))
    narrow = f"({l}WIDE_INTEGRAL == 0 && {l}SUM_SHIFT + {l}INTEGRAL_SHIFT_DOWN > 29)"
    return (f"{l}SUM_SHIFT < 0 || {l}SUM_SHIFT > {SUM_SHIFT_MAX} || {shifts} || {narrow}",
            f"the {l}*_SHIFT* scaling is not one avrpid supports: run avrpid gen instead of editing it")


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


def template_environment(package: str, autoescape: bool) -> jinja2.Environment:
    """The jinja2 templates of ``package``; strict about undefined names, whitespace as written."""
    return jinja2.Environment(
        loader=jinja2.PackageLoader(package, "templates"),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=autoescape,
    )


_environment = template_environment("avrpid.gen", autoescape=False)


def c_string(text: str) -> str:
    """``text`` as the body of a C string literal that is also safe inside a comment.

    Backslashes, quotes and control characters are escaped, ``?`` too (no trigraph can form), and
    the ``/`` of ``*/`` and the ``*`` of ``/*`` are octal escapes, so no path can end or nest a comment,
    or inject code.
    """
    escaped = []
    for index, character in enumerate(text):
        if character in '\\"?':
            escaped.append("\\" + character)
        elif character == "/" and index and text[index - 1] == "*":
            escaped.append("\\057")
        elif character == "*" and index and text[index - 1] == "/":
            escaped.append("\\052")
        elif character == "\n":
            escaped.append("\\n")
        elif not character.isprintable() or not character.isascii():
            escaped.extend(f"\\{byte:03o}" for byte in character.encode("utf-8"))
        else:
            escaped.append(character)
    return "".join(escaped)


def factor_table(derived: Derived) -> str:
    """What `avrpid check` prints for one controller: its scaling and every factor with its quantisation."""
    layout = derived.layout
    lines = [f"controller {derived.config.name}"] if derived.config.name else []
    lines += [f"scaling: sum in 1/{1 << layout.sum_shift} output counts, P shifted down {layout.p_shift_down}, "
             f"D {layout.d_shift_down}, integral in 1/{1 << layout.integral_shift} output counts"
             + (" (64-bit)" if layout.wide_integral else "")]
    lines += [f"{_FACTOR_MACROS[factor.name][0]:<22} {factor.value:>6}  "
              f"{_quantisation(factor, _FACTOR_MACROS[factor.name][1])}" for factor in derived.factors]
    return "\n".join(lines)


def render(derived: Derived | Sequence[Derived], source_text: str) -> str:
    """The complete pid_config.h for one controller or several; the same inputs always give the same bytes."""
    items = [derived] if isinstance(derived, Derived) else list(derived)
    layouts, controllers = controllers_of(items)
    sections = _layout_sections(layouts, controllers) + [
        (f"{controller.title} (layout {controller.layout_index})", _controller_macros(controller))
        for controller in controllers]
    origins = [(controller.name, controller.derived.config.gains_origin) for controller in controllers]
    return _environment.get_template("pid_config.h.j2").render(
        version=__version__,
        api_version=API_VERSION,
        source=c_string(items[0].config.source),
        source_digest=hashlib.sha256(source_text.encode("utf-8")).hexdigest(),
        origins=origins,
        sections=_aligned(sections),
        controllers=[{
            "title": controller.title,
            "params": f"{controller.macro_prefix}PARAMS_INIT",
            "params_init": params_initialiser(controller, layouts),
            "type_hint": f"pid_params_t params = {controller.macro_prefix}PARAMS_INIT;",
            "functions": _functions(controller),
            "checks": _checks(controller),
        } for controller in controllers],
        layout_checks=[_layout_checks(index) for index in range(len(layouts))],
    )


def write_if_changed(path: Path, text: str, create_directory: bool = False) -> bool:
    """Atomically replace ``path`` with ``text`` unless it already holds it; True if written.

    The directory must exist unless ``create_directory`` (the build tooling's own outputs) is set.
    """
    data = text.encode("utf-8")
    try:
        if path.read_bytes() == data:
            return False
    except FileNotFoundError:
        pass
    if create_directory:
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


def _macro_values(text: str) -> dict[str, str]:
    return dict(re.findall(r"^#define\s+(PID_[A-Z0-9_]+)[ \t]+(\S+)", text, re.MULTILINE))


def read_layouts(path: Path) -> list[Layout]:
    """The layouts a generated pid_config.h defines, in index order, read back from its macros."""
    values = _macro_values(path.read_text(encoding="utf-8"))
    return [macros.layout_from_tokens(values, index) for index in range(int(values["PID_LAYOUT_COUNT"]))]


def controller_count(path: Path) -> int:
    """How many controllers a generated pid_config.h describes."""
    return int(_macro_values(path.read_text(encoding="utf-8"))["PID_CONTROLLER_COUNT"])


def read_layout(path: Path) -> Layout:
    """The layout of a generated pid_config.h with one layout."""
    layouts = read_layouts(path)
    if len(layouts) != 1:
        raise ValueError(f"{path} has {len(layouts)} layouts; use read_layouts")
    return layouts[0]
