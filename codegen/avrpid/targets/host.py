"""The firmware's pid.c compiled for the host through cffi (API mode, out of line).

The module is built from the unchanged firmware sources plus a generated
pid_config.h; its macros reach Python through ``#define X ...`` in the cdef,
so the C compiler, not this file, supplies their values.
"""

from __future__ import annotations

import dataclasses
import functools
import re
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from types import ModuleType
from typing import Literal

from avrpid import autotune
from avrpid.gen import header, macros
from avrpid.model import Layout, PidParams
from avrpid.targets import cbuild
from avrpid.targets.paths import AUTOTUNE_SOURCE, GAINS_SOURCE, INCLUDE, LIBRARY_SOURCES, library_files

Variant = Literal["plain", "ubsan", "clang-ubsan"]
#: The variants under a sanitizer: any undefined behaviour aborts the process.
SANITIZED: tuple[Variant, ...] = ("ubsan", "clang-ubsan")
VARIANTS: tuple[Variant, ...] = ("plain", *SANITIZED)

_SANITIZE = ["-O1", "-g", "-fsanitize=undefined", "-fno-sanitize-recover=all"]


@dataclass(frozen=True)
class VariantFlags:
    compile_args: tuple[str, ...]
    link_args: tuple[str, ...]
    compiler: str | None = None  # None: the compiler Python was built with (gcc)


@functools.cache
def variant_flags(variant: Variant) -> VariantFlags:
    """How a variant is compiled. clang instruments products that gcc narrows before its sanitizer sees
    them (a uint16_t product promoted to a 32-bit int), so both sanitizers run; clang's runtime is a
    shared library, found through the module's rpath."""
    if variant == "plain":
        return VariantFlags(("-O2",), ())
    if variant == "ubsan":
        return VariantFlags((*_SANITIZE,), ("-fsanitize=undefined",))
    runtime = subprocess.run(["clang", "--print-file-name=libclang_rt.ubsan_standalone-x86_64.so"],
                             capture_output=True, text=True, check=True).stdout.strip()
    return VariantFlags((*_SANITIZE,), ("-fsanitize=undefined", "-shared-libsan",
                                        f"-Wl,-rpath,{Path(runtime).parent}"), "clang")


_OPTIONAL_TYPES = {  # pid_params_t fields that only some layouts have, and the type of each
    "p_setpoint_factor": "int16_t", "d_setpoint_factor": "int16_t",
    "filter_factor": "uint16_t", "tracking_factor": "uint16_t",
}
CORE_FIELDS = ("p_factor", "i_factor", "d_factor", "output_min", "output_max", "integral_min", "integral_max")


def params_fields(layouts: Sequence[Layout]) -> list[str]:
    """pid_params_t's fields in a header with these layouts, in order."""
    return [*CORE_FIELDS, *header.optional_fields(layouts)]


def header_params(params: PidParams, layouts: Sequence[Layout]) -> PidParams:
    """``params`` as a pid_params_t of a header with these layouts holds them: 0 in the fields it lacks."""
    present = set(params_fields(layouts))
    return replace(params, **{field.name: 0 for field in fields(PidParams)
                              if field.name not in present and field.name != "scaling"})


#: pid_scaling_t's fields, in order.
SCALING_FIELDS = ("sum_shift", "p_shift_down", "d_shift_down", "integral_shift_down")


def scaling_values(params: PidParams, layout: Layout) -> list[int]:
    """pid_params_t::scaling for ``params`` on ``layout``: their own, or the layout's shifts where they have
    none (as the model reads them)."""
    scaling = params.scaling or layout.scaling
    return [getattr(scaling, name) for name in SCALING_FIELDS]


def params_values(params: PidParams, layouts: Sequence[Layout], layout: Layout | None = None) -> dict[str, object]:
    """pid_params_t's initialiser for cffi; a missing scaling is that of ``layout`` (the first by default)."""
    values: dict[str, object] = {name: getattr(params, name) for name in params_fields(layouts)}
    values["scaling"] = dict(zip(SCALING_FIELDS, scaling_values(params, layout or layouts[0])))
    return values


#: pid.h's pid_gains_t, which both cdefs below declare.
_GAINS_CDEF = """typedef struct {
    float kp, ti, td, sample_period, b, c, n, tt;
    int16_t output_min, output_max, max_i_term, input_min, input_max;
    uint8_t allow_coarse;
} pid_gains_t;
"""


def api_cdef(layouts: Sequence[Layout]) -> str:
    """The cdef of pid.h for these layouts; cffi checks it against the real header when compiling."""
    optional = "".join(f"    {_OPTIONAL_TYPES[name]} {name};\n" for name in header.optional_fields(layouts))
    wide = "    int64_t wide_integral;\n" if any(layout.wide_integral for layout in layouts) else ""
    per_layout = "".join(f"""
void pid_init_l{index}(pid_state_t *state, const pid_params_t *params);
int16_t pid_step_l{index}(pid_state_t *state, int16_t setpoint, int16_t measurement);
int8_t pid_set_params_l{index}(pid_state_t *state, const pid_params_t *params);
void pid_set_manual_l{index}(pid_state_t *state, int16_t output);
int8_t pid_params_from_gains_l{index}(pid_params_t *params, const pid_gains_t *gains);"""
                         for index in range(len(layouts)))
    return f"""
typedef struct {{
    uint8_t sum_shift;
    uint8_t p_shift_down;
    uint8_t d_shift_down;
    uint8_t integral_shift_down;
}} pid_scaling_t;
typedef struct {{
    int16_t p_factor;
    int16_t i_factor;
    int16_t d_factor;
    int16_t output_min;
    int16_t output_max;
    int32_t integral_min;
    int32_t integral_max;
{optional}    pid_scaling_t scaling;
}} pid_params_t;
{_GAINS_CDEF}typedef struct {{
    int32_t integral;
    uint8_t flags;
{wide}    ...;
}} pid_state_t;
{per_layout}
void pid_set_automatic(pid_state_t *state);
void pid_reset_integrator(pid_state_t *state);
"""


_HOST_CDEF = """
int32_t avrpid_host_probe_add(int32_t a, int32_t b);
void avrpid_host_steps(pid_state_t *state, int layout, const int16_t *setpoints, const int16_t *measurements,
                       int16_t *outputs, size_t count);
"""

_SOURCE = """
#include <stddef.h>
#include "pid.h"

/* A signed addition compiled with the library's own flags: the tests make it overflow, to show that the
 * sanitized variants really abort on undefined behaviour. */
int32_t avrpid_host_probe_add(int32_t a, int32_t b)
{
    return a + b;
}

/* Runs many steps per call from Python, so property tests are not bound by call overhead. */
void avrpid_host_steps(pid_state_t *state, int layout, const int16_t *setpoints, const int16_t *measurements,
                       int16_t *outputs, size_t count)
{
    for (size_t i = 0; i < count; i++) {
        switch (layout) {
#if PID_LAYOUT_COUNT > 1
        case 1: outputs[i] = pid_step_l1(state, setpoints[i], measurements[i]); break;
#endif
#if PID_LAYOUT_COUNT > 2
        case 2: outputs[i] = pid_step_l2(state, setpoints[i], measurements[i]); break;
#endif
#if PID_LAYOUT_COUNT > 3
        case 3: outputs[i] = pid_step_l3(state, setpoints[i], measurements[i]); break;
#endif
        default: outputs[i] = pid_step_l0(state, setpoints[i], measurements[i]); break;
        }
    }
}
"""


def macro_names(*headers: Path) -> list[str]:
    """Object-like macros the headers define, except include guards."""
    names: list[str] = []
    for path in headers:
        for name in re.findall(r"^#define\s+([A-Z][A-Z0-9_]*)[ \t]+\S", path.read_text(), re.MULTILINE):
            if name not in names and not name.endswith("_INIT"):
                names.append(name)
    return names


def build(config_header: Path, variant: Variant = "plain") -> ModuleType:
    """The compiled controller for the configuration in ``config_header`` (a generated pid_config.h)."""
    flags = variant_flags(variant)
    config_header = config_header.resolve()
    pid_header = INCLUDE / "pid.h"
    macros = "".join(f"#define {name} ...\n" for name in macro_names(pid_header, config_header))
    return cbuild.build(
        f"_avrpid_host_{variant.replace('-', '_')}",
        api_cdef(header.read_layouts(config_header)) + _HOST_CDEF + macros,
        _SOURCE,
        sources=LIBRARY_SOURCES,
        include_dirs=[INCLUDE, config_header.parent],
        depends=[*library_files(), config_header],
        compile_args=flags.compile_args,
        link_args=flags.link_args,
        compiler=flags.compiler,
    )


def layouts_of(module: ModuleType) -> list[Layout]:
    """The layouts a compiled module was built with, from the macros its compiler saw."""
    lib = module.lib
    return [macros.layout_from_compiler(lambda name: getattr(lib, name), index)
            for index in range(lib.PID_LAYOUT_COUNT)]


class HostPid:
    """One pid_state_t in a compiled module, stepped by layout ``layout_index``'s functions, with the model's
    interface."""

    def __init__(self, module: ModuleType, params: PidParams, layout_index: int = 0) -> None:
        self._ffi, self._lib = module.ffi, module.lib
        self.layouts = layouts_of(module)
        self.layout = self.layouts[layout_index]
        self.layout_index = layout_index
        self._step = getattr(self._lib, f"pid_step_l{layout_index}")
        self._state = self._ffi.new("pid_state_t *")
        getattr(self._lib, f"pid_init_l{layout_index}")(self._state, self._params(params))

    def _params(self, params: PidParams) -> object:
        return self._ffi.new("pid_params_t *", params_values(params, self.layouts, self.layout))

    def step(self, setpoint: int, measurement: int) -> int:
        return int(self._step(self._state, setpoint, measurement))

    def steps(self, setpoints: list[int], measurements: list[int]) -> list[int]:
        count = len(setpoints)
        outputs = self._ffi.new("int16_t[]", count)
        self._lib.avrpid_host_steps(self._state, self.layout_index, self._ffi.new("int16_t[]", setpoints),
                                    self._ffi.new("int16_t[]", measurements), outputs, count)
        return list(outputs)

    def reset_integrator(self) -> None:
        self._lib.pid_reset_integrator(self._state)

    def set_params(self, params: PidParams) -> int:
        return int(getattr(self._lib, f"pid_set_params_l{self.layout_index}")(self._state, self._params(params)))

    def set_manual(self, output: int) -> None:
        getattr(self._lib, f"pid_set_manual_l{self.layout_index}")(self._state, output)

    def set_automatic(self) -> None:
        self._lib.pid_set_automatic(self._state)

    @property
    def integral(self) -> int:
        return int(self._state.wide_integral if self.layout.wide_integral else self._state.integral)


def autotune_cdef() -> str:
    """pid_autotune.h as cffi reads it: its declarations without comments, preprocessor lines or the C++
    guard, after pid.h's pid_gains_t, and its integer constants; cffi checks them against the real header
    when compiling."""
    text = (INCLUDE / "pid_autotune.h").read_text(encoding="utf-8").replace("\\\n", "")
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.DOTALL)
    kept = [line for line in text.splitlines()
            if line.strip() and not line.lstrip().startswith("#") and line.strip() not in ('extern "C" {', "}")]
    constants = re.findall(r"^#define (PID_AUTOTUNE_[A-Z0-9_]+) ", text, re.MULTILINE)
    return _GAINS_CDEF + "\n".join(kept) + "".join(f"\n#define {name} ..." for name in constants) + "\n"


def build_autotune(config_header: Path, variant: Variant = "plain") -> ModuleType:
    """pid_autotune.c for the host, with pid_gains.c, whose exact integers it shares (its gains function fills
    pid.h's pid_gains_t, hence the header)."""
    flags = variant_flags(variant)
    config_header = config_header.resolve()
    return cbuild.build(
        f"_avrpid_autotune_{variant.replace('-', '_')}", autotune_cdef(), '#include "pid_autotune.h"\n',
        sources=[AUTOTUNE_SOURCE, GAINS_SOURCE], include_dirs=[INCLUDE, config_header.parent],
        depends=[*library_files(), config_header], compile_args=flags.compile_args, link_args=flags.link_args,
        compiler=flags.compiler)


class HostTuner:
    """pid_autotune_t in a compiled module, with avrpid.autotune.Tuner's interface."""

    def __init__(self, module: ModuleType, config: autotune.Config, measurement: int) -> None:
        self._ffi, self._lib = module.ffi, module.lib
        self._config = self._ffi.new("pid_autotune_config_t *", dataclasses.asdict(config))
        self._tuner = self._ffi.new("pid_autotune_t *")
        self._lib.pid_autotune_start(self._tuner, self._config, measurement)

    def step(self, measurement: int) -> int:
        return int(self._lib.pid_autotune_step(self._tuner, measurement))

    @property
    def status(self) -> int:
        return int(self._lib.pid_autotune_status(self._tuner))

    def result(self) -> autotune.Result | None:
        result = self._ffi.new("pid_autotune_result_t *")
        if self._lib.pid_autotune_result(self._tuner, result) != autotune.DONE:
            return None
        return autotune.Result(result.ku_numerator, result.ku_denominator, result.period_sum, result.swing_sum,
                               result.cycles)

    def gains(self, rule: str) -> tuple[float, float, float, float] | None:
        gains = self._ffi.new("pid_gains_t *")
        if self._lib.pid_autotune_gains(self._tuner, autotune.rule_code(rule), gains) != autotune.DONE:
            return None
        return (gains.kp, gains.ti, gains.td, gains.sample_period)

    def report(self) -> str:
        line = self._ffi.new("char[]", self._lib.PID_AUTOTUNE_REPORT_MAX + 1)
        length = self._lib.pid_autotune_report(self._tuner, line)
        return self._ffi.string(line, length).decode()
