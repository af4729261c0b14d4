"""pid_params_from_gains() on the device: its cycles over random points of its domain (gains.json).

Each point runs in simavr on the Arduino library's general controller, and its result is compared with
the specification (avrpid.gen.gains_to_params) bit for bit.
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from pathlib import Path

from avrpid.gen import config as config_module
from avrpid.gen import factors, gains_to_params
from avrpid.gen import header as header_module
from avrpid.report import reports
from avrpid.sim import vectors
from avrpid.targets import host, simavr
from avrpid.targets.avrbuild import Target
from avrpid.targets.paths import BUILD, FIRMWARE

#: The feature set measured: the Arduino library's general controller.
GENERAL = FIRMWARE / "arduino" / "general.toml"
#: Random points of the domain per target (vectors.random_gains, a fixed seed).
POINTS = 200
TARGETS = (Target("atmega328p", "-Os"), Target("atmega328p", "-O2"))


@dataclass(frozen=True)
class GainsRow:
    target: str
    points: int
    accepted: int  # points the function took (the rest it refused, naming a field)
    minimum: int  # cycles of an accepted call, first instruction through ret
    maximum: int
    mean: float
    refused_maximum: int  # the longest refusal
    bit_exact: bool  # every status and every parameter equals the specification's


def general_header() -> Path:
    output = BUILD / "reports" / "gains" / "pid_config.h"
    derived = factors.derive(config_module.load(GENERAL))
    header_module.write_if_changed(output, header_module.render(derived, GENERAL.read_text(encoding="utf-8")),
                                   create_directory=True)
    return output


def measure(target: Target) -> GainsRow:
    runner = simavr.VectorRunner(target, general_header(), gains=True)
    layout = runner.layout
    rng = random.Random("gains-report")
    accepted: list[int] = []
    refused: list[int] = []
    exact = True
    for _ in range(POINTS):
        gains = vectors.random_gains(rng, layout)
        status, params = runner.params_from_gains(gains)
        cycles = runner.take_cycles().maximum
        try:
            expected = gains_to_params.params_from_gains(gains, layout)
            expected_status = 0
        except gains_to_params.GainsError as error:
            expected, expected_status = None, error.code
        if status:
            refused.append(cycles)
            exact &= status == expected_status
        else:
            accepted.append(cycles)
            exact &= expected is not None and params == host.header_params(expected, [layout])
    return GainsRow(target.flags, POINTS, len(accepted), min(accepted), max(accepted),
                    sum(accepted) / len(accepted), max(refused), exact)


def gains_report() -> tuple[list[GainsRow], str]:
    rows = [measure(target) for target in TARGETS]
    path = reports.write_json("gains.json", rows)
    table = reports.text_table(
        ["target", "points", "accepted", "min", "max", "mean", "longest refusal", "bit-exact"],
        [[row.target, str(row.points), str(row.accepted), str(row.minimum), str(row.maximum), f"{row.mean:.0f}",
          str(row.refused_maximum), "yes" if row.bit_exact else "NO"] for row in rows])
    return rows, (f"pid_params_from_gains cycles per call on the general controller (simavr, random points of the "
                  f"domain)\n{table}\n-> {path}")
