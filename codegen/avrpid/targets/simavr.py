"""Run the controller on simulated AVR cores with libsimavr (cffi, API mode).

The instruction loops live in simavr_driver.c; Python only moves batches of
vectors in and out of the simulated RAM between runs.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from avrpid.gen import header
from avrpid.model import PidParams, Scaling
from avrpid.targets import avrbuild, cbuild, host, toolchain
from avrpid.targets.avrbuild import Target

_HERE = Path(__file__).resolve().parent

def _cdef() -> str:
    """The avr_t fields the driver's callers touch, then simavr_driver.h without its # lines."""
    header = (_HERE / "simavr_driver.h").read_text()
    declarations = "\n".join(line for line in header.splitlines() if not line.lstrip().startswith("#"))
    return """
typedef uint64_t avr_cycle_count_t;
typedef struct avr_t {
    avr_cycle_count_t cycle;
    uint32_t pc;
    uint8_t *data;
    ...;
} avr_t;
typedef struct avr_irq_t avr_irq_t;
""" + declarations


#: struct codes of pid_params_t's fields on AVR (no padding, little endian)
_FIELD_CODES = {"p_factor": "h", "i_factor": "h", "d_factor": "h", "output_min": "h", "output_max": "h",
                "integral_min": "i", "integral_max": "i", "p_setpoint_factor": "h", "d_setpoint_factor": "h",
                "filter_factor": "H", "tracking_factor": "H"}
_RUNNER_STEP, _RUNNER_INIT, _RUNNER_RESET_INTEGRATOR, _RUNNER_SET_PARAMS = 0, 1, 2, 3
_RUNNER_SET_MANUAL, _RUNNER_SET_AUTOMATIC, _RUNNER_PARAMS_FROM_GAINS = 4, 5, 6
#: pid_gains_t as AVR lays it out: eight floats, five int16 and a byte.
_GAINS_FORMAT = "<8f5hB"
GAINS_FIELDS = ("kp", "ti", "td", "sample_period", "b", "c", "n", "tt", "output_min", "output_max", "max_i_term",
                "input_min", "input_max", "allow_coarse")
_CYCLE_BUDGET_PER_BATCH = 10_000_000


class SimulationError(RuntimeError):
    pass


def driver() -> ModuleType:
    """The compiled libsimavr driver (simavr_driver.c), built on first use."""
    toolchain.require()
    return cbuild.build(
        "_avrpid_simavr",
        _cdef(),
        '#include "simavr_driver.h"',
        sources=[_HERE / "simavr_driver.c"],
        include_dirs=[_HERE],
        depends=[_HERE / "simavr_driver.h"],
        compile_args=["-O2"],
        libraries=["simavr"],
    )


@dataclass(frozen=True)
class CallCycles:
    """Exact cycles per call of pid_step, first instruction through ret."""

    calls: int
    minimum: int
    maximum: int
    total: int

    @property
    def mean(self) -> float:
        return self.total / self.calls if self.calls else 0.0


class VectorRunner:
    """firmware/harness/vector_runner.c on one simulated core."""

    def __init__(self, target: Target, config_header: Path, layout_index: int = 0, gains: bool = False) -> None:
        module = driver()
        self._ffi, self._lib = module.ffi, module.lib
        self.target = target
        self.config_header = config_header
        self.layouts = header.read_layouts(config_header)
        self.select_layout(layout_index)
        self._fields = host.params_fields(self.layouts)
        self._params_format = "<" + "".join(_FIELD_CODES[name] for name in self._fields) + "4B"
        elf = avrbuild.vector_runner(target, config_header, gains)
        self.elf = elf
        symbols = avrbuild.symbols(elf)
        self._symbols = {name: symbol.address for name, symbol in symbols.items()}
        self.batch = symbols["runner_outputs"].size // 2
        self._avr = self._lib.avrpid_sim_load(str(elf).encode(), target.mcu.encode(), target.f_cpu)
        if self._avr == self._ffi.NULL:
            raise SimulationError(f"libsimavr could not load {elf} as {target.mcu}")
        self._cycles = self._ffi.new("avrpid_call_cycles_t *")
        self._successors = self._ffi.NULL
        # Let the C runtime initialise RAM before anything is written into it.
        self._check(self._lib.avrpid_sim_run_to(self._avr, self._symbols["main"], _CYCLE_BUDGET_PER_BATCH),
                    "reaching main")

    def select_layout(self, index: int, slot: int = 0) -> None:
        """From the next command on, drive layout ``index``'s functions on the harness's state ``slot``, one per
        controller of the header."""
        self.layout = self.layouts[index]
        self.layout_index = index
        self.slot = slot
        #: The function this runner steps and whose calls it counts.
        self.step_function = f"pid_step_l{index}"

    def _check(self, status: int, doing: str) -> None:
        if status != self._lib.AVRPID_SIM_OK:
            why = "stopped" if status == self._lib.AVRPID_SIM_STOPPED else "ran out of cycles"
            raise SimulationError(f"{self.target.label}: the simulated core {why} while {doing}")

    def _write(self, address: int, data: bytes) -> None:
        self._ffi.memmove(self._avr.data + address, data, len(data))

    def _read(self, address: int, size: int) -> bytes:
        return bytes(self._ffi.buffer(self._avr.data + address, size))

    def _batch(self, command: int, samples: Sequence[tuple[int, int]]) -> list[int]:
        count = len(samples)
        self._write(self._symbols["runner_setpoints"], struct.pack(f"<{count}h", *(s for s, _ in samples)))
        self._write(self._symbols["runner_measurements"], struct.pack(f"<{count}h", *(m for _, m in samples)))
        self._write(self._symbols["runner_count"], bytes([count]))
        self._write(self._symbols["runner_command"], bytes([command]))
        self._write(self._symbols["runner_layout"], bytes([self.layout_index]))
        self._write(self._symbols["runner_slot"], bytes([self.slot]))
        self._write(self._symbols["runner_busy"], b"\x01")
        self._check(self._lib.avrpid_sim_run_until_clear(
            self._avr, self._symbols["runner_busy"], self._symbols[self.step_function],
            _CYCLE_BUDGET_PER_BATCH, self._cycles, self._successors), "running a batch")
        return list(struct.unpack(f"<{count}h", self._read(self._symbols["runner_outputs"], 2 * count)))

    def _write_params(self, params: PidParams) -> None:
        self._write(self._symbols["runner_params"], struct.pack(
            self._params_format, *(getattr(params, name) for name in self._fields),
            *host.scaling_values(params, self.layout)))

    def init(self, params: PidParams) -> None:
        self._write_params(params)
        self._batch(_RUNNER_INIT, [])

    def reset_integrator(self) -> None:
        self._batch(_RUNNER_RESET_INTEGRATOR, [])

    def set_params(self, params: PidParams) -> int:
        self._write_params(params)
        self._batch(_RUNNER_SET_PARAMS, [])
        return struct.unpack("<b", self._read(self._symbols["runner_status"], 1))[0]

    def set_manual(self, output: int) -> None:
        self._write(self._symbols["runner_manual_output"], struct.pack("<h", output))
        self._batch(_RUNNER_SET_MANUAL, [])

    def set_automatic(self) -> None:
        self._batch(_RUNNER_SET_AUTOMATIC, [])

    def params_from_gains(self, gains: object) -> tuple[int, PidParams]:
        """pid_params_from_gains() of the selected layout on ``gains`` (a PhysicalGains): its result and the
        parameters it left (the previous ones where it refused); counts its cycles as take_cycles() reports."""
        self._write(self._symbols["runner_gains"], struct.pack(
            _GAINS_FORMAT, *(int(value) if isinstance(value, bool) else value
                             for value in (getattr(gains, name) for name in GAINS_FIELDS))))
        stepped, self.step_function = self.step_function, f"pid_params_from_gains_l{self.layout_index}"
        try:
            self._batch(_RUNNER_PARAMS_FROM_GAINS, [])
        finally:
            self.step_function = stepped
        status = struct.unpack("<b", self._read(self._symbols["runner_status"], 1))[0]
        size = struct.calcsize(self._params_format)
        values = struct.unpack(self._params_format, self._read(self._symbols["runner_params"], size))
        named = dict(zip(self._fields, values))
        params = PidParams(**named, scaling=Scaling(*values[len(self._fields):]))
        return status, params

    @property
    def integral(self) -> int:
        """pid_state_t.integral (wide_integral in a wide layout) after the last batch."""
        if self.layout.wide_integral:
            return struct.unpack("<q", self._read(self._symbols["runner_wide_integral"], 8))[0]
        return struct.unpack("<i", self._read(self._symbols["runner_integral"], 4))[0]

    def steps(self, samples: Iterable[tuple[int, int]]) -> list[int]:
        """pid_step over (setpoint, measurement) pairs, continuing the current state."""
        pending = list(samples)
        outputs: list[int] = []
        for start in range(0, len(pending), self.batch):
            outputs += self._batch(_RUNNER_STEP, pending[start:start + self.batch])
        return outputs

    def run(self, params: PidParams, samples: Iterable[tuple[int, int]]) -> list[int]:
        """Outputs of a freshly initialised controller, like avrpid.model.run."""
        self.init(params)
        return self.steps(samples)

    def log_successors(self, function: str) -> None:
        """From now on, record where each instruction of ``function`` went next (see successors)."""
        symbol = avrbuild.symbols(self.elf)[function]
        words = symbol.size // 2
        log = self._ffi.new("avrpid_successor_log_t *")
        log.start, log.end = symbol.address, symbol.address + symbol.size
        # The arrays must live as long as the log: keep them on the Python side.
        self._successor_arrays = (self._ffi.new("uint32_t[]", words), self._ffi.new("uint32_t[]", words),
                                  self._ffi.new("uint8_t[]", words), self._ffi.new("uint8_t[]", words))
        log.first, log.second, log.first_cycles, log.second_cycles = self._successor_arrays
        self._successors = log

    def successors(self) -> dict[int, dict[int, int]]:
        """Flash address of each instruction that ran since log_successors → {address it went on to:
        the cycles it took on the way}."""
        log = self._successors
        seen: dict[int, dict[int, int]] = {}
        for index in range((log.end - log.start) // 2):
            edges = {int(log.first[index]): int(log.first_cycles[index]),
                     int(log.second[index]): int(log.second_cycles[index])}
            edges.pop(0, None)
            if edges:
                seen[log.start + 2 * index] = edges
        return seen

    def take_cycles(self) -> CallCycles:
        """Cycle statistics of the pid_step calls since the last take, and restart counting."""
        counts = self._cycles
        taken = CallCycles(int(counts.calls), int(counts.min), int(counts.max), int(counts.total))
        counts.calls = counts.min = counts.max = counts.total = 0
        return taken
