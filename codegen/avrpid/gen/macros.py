"""The one table between a :class:`~avrpid.model.Layout` and the macros of pid_config.h.

The header renderer, the header reader and the cffi side all go through it, so a layout field and
its macro cannot drift apart.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any

from avrpid.model import Layout

BOOLEAN: Mapping[Any, str] = {False: "0", True: "1"}
WEIGHTS: Mapping[Any, str] = {"zero": "PID_WEIGHT_ZERO", "one": "PID_WEIGHT_ONE", "fraction": "PID_WEIGHT_FRACTION"}
ANTI_WINDUP: Mapping[Any, str] = {False: "PID_ANTI_WINDUP_CLAMP", True: "PID_ANTI_WINDUP_BACK_CALCULATION"}


@dataclass(frozen=True)
class LayoutMacro:
    name: str  # the macro, e.g. PID_SUM_SHIFT
    field: str  # the Layout attribute it carries
    tokens: Mapping[Any, str] | None = None  # value -> C token; None: the value is a decimal integer

    def name_for(self, index: int) -> str:
        """The macro of layout ``index`` in pid_config.h: PID_SUM_SHIFT of layout 1 is PID_L1_SUM_SHIFT."""
        return f"PID_L{index}_{self.name.removeprefix('PID_')}"

    def token(self, layout: Layout) -> str:
        value = getattr(layout, self.field)
        return str(value) if self.tokens is None else self.tokens[value]

    def value(self, token: str) -> Any:
        """The Layout value behind a header's ``token``."""
        if self.tokens is None:
            return int(token)
        return next(value for value, candidate in self.tokens.items() if candidate == token)

    def compiled_value(self, number: int, resolve: Callable[[str], int]) -> Any:
        """The Layout value behind the integer a compiler gave this macro; ``resolve`` gives its tokens'."""
        if self.tokens is None:
            return number
        return next(value for value, candidate in self.tokens.items()
                    if (int(candidate) if candidate.isdigit() else resolve(candidate)) == number)


LAYOUT_MACROS: tuple[LayoutMacro, ...] = (
    LayoutMacro("PID_SUM_SHIFT", "sum_shift"),
    LayoutMacro("PID_P_SHIFT_DOWN", "p_shift_down"),
    LayoutMacro("PID_D_SHIFT_DOWN", "d_shift_down"),
    LayoutMacro("PID_INTEGRAL_SHIFT_DOWN", "integral_shift_down"),
    LayoutMacro("PID_WIDE_INTEGRAL", "wide_integral", BOOLEAN),
    LayoutMacro("PID_INTEGRAL_ACTION", "integral_action", BOOLEAN),
    LayoutMacro("PID_DERIVATIVE_ACTION", "derivative_action", BOOLEAN),
    LayoutMacro("PID_REVERSE_ACTING", "reverse", BOOLEAN),
    LayoutMacro("PID_SETPOINT_WEIGHT_P", "setpoint_weight_p", WEIGHTS),
    LayoutMacro("PID_SETPOINT_WEIGHT_D", "setpoint_weight_d", WEIGHTS),
    LayoutMacro("PID_DERIVATIVE_FILTER", "derivative_filter", BOOLEAN),
    LayoutMacro("PID_ANTI_WINDUP", "back_calculation", ANTI_WINDUP),
    LayoutMacro("PID_FIXED_SCALING", "fixed_scaling", BOOLEAN),
)
BY_NAME = {macro.name: macro for macro in LAYOUT_MACROS}

# Every Layout field has exactly one macro.
assert sorted(macro.field for macro in LAYOUT_MACROS) == sorted(field.name for field in fields(Layout))


def layout_from_tokens(tokens: Mapping[str, str], index: int) -> Layout:
    """Layout ``index`` as the macro tokens of a header text select it (macro name -> token)."""
    return Layout(**{macro.field: macro.value(tokens[macro.name_for(index)]) for macro in LAYOUT_MACROS})


def layout_from_compiler(resolve: Callable[[str], int], index: int) -> Layout:
    """Layout ``index`` as a compiled unit saw it, where ``resolve`` gives the integer value of a macro."""
    return Layout(**{macro.field: macro.compiled_value(resolve(macro.name_for(index)), resolve)
                     for macro in LAYOUT_MACROS})
