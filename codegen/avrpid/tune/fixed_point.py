"""The real fixed-point controller (pid.c) in the loop with a sampled plant: the one place avrpid.tune runs C.

A configuration goes the user's way, ``avrpid gen`` to a pid_config.h, then pid.c and the plant are
stepped together in C (avrpid.sim.batch), exactly as avrpid.sim.simulation.closed_loop would step them.
The compiled code depends on the header's layout only (the factors and limits reach pid_init at run
time), so configurations of one layout share a build.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from types import ModuleType

from avrpid.gen import generator
from avrpid.gen.factors import Derived
from avrpid.model import Layout
from avrpid.sim import batch
from avrpid.sim import simulation as sim
from avrpid.targets.paths import BUILD


def generated_header(config_text: str) -> Path:
    """pid_config.h as ``avrpid gen`` writes it for ``config_text``, under build/tune/<digest>/."""
    directory = BUILD / "tune" / hashlib.sha256(config_text.encode("utf-8")).hexdigest()[:16]
    directory.mkdir(parents=True, exist_ok=True)
    source = directory / "config.toml"
    if not source.exists() or source.read_text(encoding="utf-8") != config_text:
        source.write_text(config_text, encoding="utf-8")
    output = directory / "pid_config.h"
    generator.generate(source, output)
    return output


_modules: dict[Layout, ModuleType] = {}


def module(config_text: str, derived: Derived) -> ModuleType:
    """pid.c and the batch loop compiled against the configuration's header, one build per layout."""
    if derived.layout not in _modules:
        _modules[derived.layout] = batch.build(generated_header(config_text))
    return _modules[derived.layout]


def closed_loop(config_text: str, derived: Derived, plant: sim.LinearPlant, setpoints: list[int],
                loads: list[float] | None = None) -> sim.Trajectory:
    """y and u of pid.c with the configuration's factors against ``plant`` (measurement rounded to counts)."""
    return batch.run(module(config_text, derived), derived.params, plant, setpoints, loads)
