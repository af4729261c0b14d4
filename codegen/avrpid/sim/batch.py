"""Closed-loop simulation in C: pid.c and a linear plant stepped together, N samples per call."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

from avrpid.gen import header
from avrpid.model import PidParams
from avrpid.sim import simulation as sim
from avrpid.targets import cbuild
from avrpid.targets.host import api_cdef, layouts_of, macro_names, params_values
from avrpid.targets.paths import INCLUDE, LIBRARY_SOURCES, library_files

_HERE = Path(__file__).resolve().parent


def build(config_header: Path) -> ModuleType:
    """batch.c and pid.c compiled against ``config_header`` (a generated pid_config.h)."""
    config_header = config_header.resolve()
    text = (_HERE / "batch.h").read_text()
    declarations = "\n".join(line for line in text.splitlines()
                             if not line.lstrip().startswith("#") and "enum" not in line)
    cdef = api_cdef([header.read_layout(config_header)]) + declarations + "".join(
        f"#define {name} ...\n" for name in ("AVRPID_BATCH_MAX_STATES", "AVRPID_BATCH_MAX_DEAD_TIME",
                                             *macro_names(INCLUDE / "pid.h", config_header)))
    return cbuild.build(
        "_avrpid_batch",
        cdef,
        '#include "batch.h"',
        sources=[*LIBRARY_SOURCES, _HERE / "batch.c"],
        include_dirs=[INCLUDE, _HERE, config_header.parent],
        depends=[*library_files(), _HERE / "batch.h", config_header],
        compile_args=["-O2"],
        libraries=["m"],
    )


class BatchRun:
    """One closed-loop simulation with its C buffers allocated; execute() runs it, trajectory() reads it."""

    def __init__(self, module: ModuleType, params: PidParams, plant: sim.LinearPlant, setpoints: list[int],
                 load: list[float] | None = None,
                 measurement_limits: tuple[int, int] = (sim.INT16_MIN, sim.INT16_MAX),
                 change: tuple[int, PidParams] | None = None) -> None:
        ffi, self._lib = module.ffi, module.lib
        self._plant = plant
        states = len(plant.a)
        self._description = ffi.new("avrpid_plant_t *")
        self._description.states = states
        for i in range(states):
            for j in range(states):
                self._description.a[i][j] = plant.a_discrete[i][j]
            self._description.b[i] = plant.b_discrete[i]
            self._description.c[i] = plant.c[i]
        self._description.dead_time_samples = plant.dead_time_samples
        self._description.measurement_min, self._description.measurement_max = measurement_limits
        self._params = ffi.new("pid_params_t *", params_values(params, layouts_of(module)))
        # pid_set_params(new) just before sample `at`, as a firmware changes gains on the running loop.
        self._change_at, self._change = 0, ffi.NULL
        if change is not None:
            self._change_at, self._change = change[0], ffi.new("pid_params_t *",
                                                                params_values(change[1], layouts_of(module)))
        self._state = ffi.new("pid_state_t *")
        self.count = len(setpoints)
        self._setpoints = ffi.new("int16_t[]", setpoints)
        self._load = ffi.new("double[]", load) if load is not None else ffi.NULL
        self.outputs = ffi.new("double[]", self.count)
        self.controls = ffi.new("int16_t[]", self.count)

    def execute(self) -> None:
        self._lib.pid_init_l0(self._state, self._params)
        if self._lib.avrpid_batch_run_changing(self._state, self._description, self._setpoints, self._load,
                                               self.count, self._change, self._change_at, self.outputs,
                                               self.controls):
            raise ValueError(f"plant {self._plant.name!r} exceeds what the batch simulator holds")

    def trajectory(self) -> sim.Trajectory:
        return sim.Trajectory(self._plant.sample_period, [float(s) for s in self._setpoints],
                              list(self.outputs), [float(u) for u in self.controls])


def run(module: ModuleType, params: PidParams, plant: sim.LinearPlant, setpoints: list[int],
        load: list[float] | None = None, measurement_limits: tuple[int, int] = (sim.INT16_MIN, sim.INT16_MAX),
        change: tuple[int, PidParams] | None = None) -> sim.Trajectory:
    """What simulation.closed_loop gives for a HostPid with ``params``, computed in C; ``change`` = (n, new):
    pid_set_params(new) just before sample n."""
    simulation = BatchRun(module, params, plant, setpoints, load, measurement_limits, change)
    simulation.execute()
    return simulation.trajectory()
