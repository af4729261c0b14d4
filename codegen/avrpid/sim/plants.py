"""Plant files: a linear plant with dead time, in the controller's counts and seconds.

A plant file (TOML) holds one table::

    [plant]
    type = "fopdt"                  # gain, time_constant, dead_time
    type = "sopdt"                  # gain, time_constants = [T1, T2], dead_time
    type = "integrating"            # gain (counts/s per output count), time_constant (optional lag), dead_time
    type = "transfer_function"      # num, den (coefficients in s, highest power first), dead_time
    name = "oven"                   # optional, for reports

Gains are measurement counts per output count; times are seconds; dead_time defaults to 0.
Scenario files embed the same table. Every problem is a ConfigError naming the key and the fix.

Sampling: the plant's input is held from kT to (k+1)T (zero-order hold) and its output read at kT.
A dead time of whole samples is a pipeline of held inputs; a fractional remainder f (0 < f < T) is
discretised exactly too: over each period the plant sees the previous held input for f and the current
one for T − f, which adds one state (the previous input) to the sampled model. Nothing is approximated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from avrpid.gen import config
from avrpid.gen.config import ConfigError
from avrpid.sim import simulation as sim

if TYPE_CHECKING:
    import control

#: Plant type -> (required keys, optional keys).
TYPES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "fopdt": (("gain", "time_constant"), ("dead_time",)),
    "sopdt": (("gain", "time_constants"), ("dead_time",)),
    "integrating": (("gain",), ("time_constant", "dead_time")),
    "transfer_function": (("num", "den"), ("dead_time",)),
}
_COMMON_KEYS = ("type", "name")
#: The kinds older scenario files named, and the plant-file table that replaces each.
FORMER_KINDS = {
    "first_order": 'type = "fopdt" (same keys: gain, time_constant, dead_time)',
    "integrator": 'type = "integrating" (same key: gain)',
    "second_order": 'type = "transfer_function" with num = [gain·ωn²], den = [1, 2·damping·ωn, ωn²]',
}


@dataclass(frozen=True)
class Plant:
    """A plant: a rational transfer function num(s)/den(s) and an input dead time."""

    kind: str  # one of TYPES
    num: tuple[float, ...]  # highest power of s first
    den: tuple[float, ...]  # highest power of s first, den[0] != 0
    dead_time: float  # seconds
    name: str = ""
    parameters: dict[str, Any] = field(default_factory=dict, compare=False)  # the table's numbers, as given

    @property
    def order(self) -> int:
        return len(self.den) - 1

    def poles(self) -> list[complex]:
        return _roots(self.den)

    def zeros(self) -> list[complex]:
        return _roots(self.num)

    @property
    def integrators(self) -> int:
        """How many poles sit at s = 0: the denominator's trailing zero coefficients."""
        return len(self.den) - len(tuple(_without_trailing_zeros(self.den)))

    @property
    def unstable_poles(self) -> list[complex]:
        """Poles in the open right half plane."""
        return [pole for pole in self.poles() if pole.real > 0 and pole != 0]

    @property
    def static_gain(self) -> float:
        """y/u at steady state; for an integrating plant, dy/dt per unit of input at steady state."""
        return self.num[-1] / _without_trailing_zeros(self.den)[-1]

    def describe(self) -> str:
        numbers = ", ".join(f"{key} = {value}" for key, value in self.parameters.items())
        return f"{self.kind} ({numbers})" if numbers else self.kind

    def state_space(self) -> tuple[sim.Matrix, list[float], list[float]]:
        """Continuous A, B, C of the rational part: as a chain of lags where the type is one, else
        the controllable canonical form."""
        gain = self.parameters.get("gain")
        if self.kind == "fopdt":
            tau = self.parameters["time_constant"]
            return [[-1.0 / tau]], [gain / tau], [1.0]
        if self.kind == "sopdt":
            first, second = self.parameters["time_constants"]
            return [[-1.0 / first, 0.0], [1.0 / second, -1.0 / second]], [gain / first, 0.0], [0.0, 1.0]
        if self.kind == "integrating":
            lag = self.parameters.get("time_constant", 0.0)
            if not lag:
                return [[0.0]], [gain], [1.0]
            return [[-1.0 / lag, 0.0], [1.0, 0.0]], [gain / lag, 0.0], [0.0, 1.0]
        return _controllable_form(self.num, self.den)

    def transfer_function(self) -> control.TransferFunction:
        """The rational part as a python-control transfer function; the dead time is ``self.dead_time``."""
        import control

        return control.tf(list(self.num), list(self.den))

    def state_space_model(self) -> control.StateSpace:
        """The rational part as a python-control state-space model, in the realisation the simulators use."""
        import control

        a, b, c = self.state_space()
        return control.ss(a, [[value] for value in b], [c], [[0.0]])

    def dead_time_split(self, sample_period: float) -> tuple[int, float]:
        """The dead time as whole samples and a remainder in seconds, 0 <= remainder < T."""
        samples = math.floor(self.dead_time / sample_period)
        remainder = self.dead_time - samples * sample_period
        # Decimal times such as 0.3 / 0.1 land a hair either side of a whole number of samples.
        if math.isclose(remainder, sample_period, rel_tol=0.0, abs_tol=1e-9 * sample_period):
            return samples + 1, 0.0
        if remainder <= 1e-9 * sample_period:
            return samples, 0.0
        return samples, remainder

    def sampled(self, sample_period: float) -> sim.LinearPlant:
        """The plant as avrpid.sim.simulation runs it at ``sample_period``: exact at every sample."""
        a, b, c = self.state_space()
        samples, remainder = self.dead_time_split(sample_period)
        label = self.name or self.kind
        if remainder == 0.0:
            return sim.LinearPlant(label, a, b, c, sample_period, samples)
        return FractionalDelayPlant(label, a, b, c, sample_period, samples, remainder)


@dataclass
class FractionalDelayPlant(sim.LinearPlant):
    """A LinearPlant whose dead time is ``dead_time_samples`` whole samples plus ``remainder`` seconds.

    The sampled state is the plant's state followed by the previously applied input; ``a``, ``b`` and
    ``c`` are the continuous model padded with that state (which does not move between samples), and
    the discrete matrices are set exactly for the split hold. Sampled simulation only: a
    ContinuousPlant (processor-in-the-loop) cannot run it.
    """

    remainder: float = 0.0
    continuous: tuple[sim.Matrix, list[float]] = field(init=False)

    def __post_init__(self) -> None:
        size = len(self.a)
        self.continuous = ([row[:] for row in self.a], self.b[:])
        late_hold_a, late_hold_b = sim.zero_order_hold(self.a, self.b, self.sample_period - self.remainder)
        _, early_hold_b = sim.zero_order_hold(self.a, self.b, self.remainder)
        # Over one period: the previous input for the first `remainder` seconds, then the current one.
        previous = [sum(late_hold_a[i][k] * early_hold_b[k] for k in range(size)) for i in range(size)]
        full_a, _ = sim.zero_order_hold(self.a, self.b, self.sample_period)
        self.a_discrete = [[*full_a[i], previous[i]] for i in range(size)] + [[0.0] * (size + 1)]
        self.b_discrete = [*late_hold_b, 1.0]
        self.a = [[*row, 0.0] for row in self.a] + [[0.0] * (size + 1)]
        self.b = [*self.b, 0.0]
        self.c = [*self.c, 0.0]
        self.reset()


def _without_trailing_zeros(coefficients: tuple[float, ...]) -> tuple[float, ...]:
    """The polynomial divided by s as often as it divides."""
    while len(coefficients) > 1 and coefficients[-1] == 0:
        coefficients = coefficients[:-1]
    return coefficients


def _roots(coefficients: tuple[float, ...]) -> list[complex]:
    """Roots of a polynomial (numpy, imported only here: the simulators run without it)."""
    import numpy

    return [complex(root) for root in numpy.roots(coefficients)] if len(coefficients) > 1 else []


def _controllable_form(num: tuple[float, ...], den: tuple[float, ...]) -> tuple[sim.Matrix, list[float], list[float]]:
    order = len(den) - 1
    lead = den[0]
    monic = [value / lead for value in den]
    padded = [0.0] * (order - len(num)) + [value / lead for value in num]  # strictly proper: len(num) <= order
    a = [[1.0 if column == row + 1 else 0.0 for column in range(order)] for row in range(order - 1)]
    a.append([-monic[order - column] for column in range(order)])
    b = [0.0] * (order - 1) + [1.0]
    c = [padded[order - 1 - column] for column in range(order)]
    return a, b, c


def _number(table: dict[str, Any], key: str, field: str) -> float:
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(field, f"must be a finite number, got {value!r}")
    return float(value)


def _positive(table: dict[str, Any], key: str, field: str, what: str) -> float:
    value = _number(table, key, field)
    if value <= 0:
        raise ConfigError(field, f"must be > 0 seconds (got {value:g}); {what}")
    return value


def _coefficients(table: dict[str, Any], key: str, field: str) -> tuple[float, ...]:
    values = table[key]
    if not isinstance(values, list) or not values:
        raise ConfigError(field, "must be a list of polynomial coefficients in s, highest power first, "
                          "e.g. [1.0, 3.0, 1.0] for s² + 3s + 1")
    numbers = tuple(_number({"v": value}, "v", f"{field}[{index}]") for index, value in enumerate(values))
    while len(numbers) > 1 and numbers[0] == 0:
        numbers = numbers[1:]
    if all(value == 0 for value in numbers):
        raise ConfigError(field, "is all zeros; give the coefficients of a non-zero polynomial")
    return numbers


def from_table(table: Any, prefix: str = "plant") -> Plant:
    """Validate a [plant] table; ``prefix`` names it in error messages."""
    if not isinstance(table, dict):
        raise ConfigError(prefix, "must be a table: [plant] with type = \"fopdt\", \"sopdt\", \"integrating\" "
                          "or \"transfer_function\"")
    kind = table.get("type")
    if "type" not in table and "kind" in table:
        replacement = FORMER_KINDS.get(table["kind"])
        fix = f"write {replacement} instead" if replacement else f"name the plant with type = one of " \
            f"{', '.join(map(repr, TYPES))}"
        raise ConfigError(f"{prefix}.kind", f"plant tables name their type, not a kind (got kind = "
                          f"{table['kind']!r}); {fix}")
    if "type" not in table:
        raise ConfigError(f"{prefix}.type", f"missing; give one of {', '.join(map(repr, TYPES))}")
    if kind not in TYPES:
        hint = " (a plant file names its type with type = ..., not kind = ...)" if "kind" in table else ""
        raise ConfigError(f"{prefix}.type", f"must be one of {', '.join(map(repr, TYPES))} (got {kind!r}){hint}")
    required, optional = TYPES[kind]
    for key in table:
        if key not in (*_COMMON_KEYS, *required, *optional):
            raise ConfigError(f"{prefix}.{key}", f"unknown key for a {kind} plant; allowed: "
                              f"{', '.join((*required, *optional, 'name'))}")
    for key in required:
        if key not in table:
            raise ConfigError(f"{prefix}.{key}", f"missing; a {kind} plant needs {', '.join(required)}")
    name = table.get("name", "")
    if not isinstance(name, str):
        raise ConfigError(f"{prefix}.name", f"must be a string, got {name!r}")

    dead_time = _number(table, "dead_time", f"{prefix}.dead_time") if "dead_time" in table else 0.0
    if dead_time < 0:
        raise ConfigError(f"{prefix}.dead_time", f"must be >= 0 seconds (got {dead_time:g}); 0 for none")
    parameters: dict[str, Any] = {}
    if kind in ("fopdt", "sopdt", "integrating"):
        gain = _number(table, "gain", f"{prefix}.gain")
        if gain == 0:
            raise ConfigError(f"{prefix}.gain", "must not be 0; give the measurement counts per output count "
                              "(negative for a plant where more output lowers the measurement)")
        parameters["gain"] = gain
    if kind == "fopdt":
        tau = _positive(table, "time_constant", f"{prefix}.time_constant", "a lag needs a positive time constant")
        parameters["time_constant"] = tau
        num, den = (gain,), (tau, 1.0)
    elif kind == "sopdt":
        field = f"{prefix}.time_constants"
        values = table["time_constants"]
        if not isinstance(values, list) or len(values) != 2:
            raise ConfigError(field, f"must be a list of two time constants [T1, T2] in seconds (got {values!r})")
        first, second = (_positive({"v": value}, "v", f"{field}[{index}]", "each lag needs a positive time "
                                   "constant; for one lag use type = \"fopdt\"") for index, value in enumerate(values))
        first, second = max(first, second), min(first, second)
        parameters["time_constants"] = [first, second]
        num, den = (gain,), (first * second, first + second, 1.0)
    elif kind == "integrating":
        lag = 0.0
        if "time_constant" in table:
            lag = _number(table, "time_constant", f"{prefix}.time_constant")
            if lag < 0:
                raise ConfigError(f"{prefix}.time_constant", f"must be >= 0 seconds (got {lag:g}); 0 or omit "
                                  "it for a pure integrator")
            if lag:
                parameters["time_constant"] = lag
        num, den = (gain,), ((lag, 1.0, 0.0) if lag else (1.0, 0.0))
    else:
        num = _coefficients(table, "num", f"{prefix}.num")
        den = _coefficients(table, "den", f"{prefix}.den")
        if len(num) >= len(den):
            what = "improper" if len(num) > len(den) else "not strictly proper (it passes the input straight " \
                "through, which a sampled loop cannot close)"
            raise ConfigError(f"{prefix}.num", f"the transfer function is {what}: the numerator has degree "
                              f"{len(num) - 1}, the denominator {len(den) - 1}; the numerator's degree must be "
                              "below the denominator's")
        parameters.update(num=list(num), den=list(den))
    if dead_time:
        parameters["dead_time"] = dead_time
    plant = Plant(kind, tuple(num), tuple(den), dead_time, name, parameters)
    if plant.num[-1] == 0:
        raise ConfigError(f"{prefix}.num", "the plant's gain at steady state is 0 (a zero at s = 0); no PID can "
                          "hold a setpoint through it")
    if plant.integrators > 1:
        raise ConfigError(f"{prefix}.den", f"has {plant.integrators} poles at s = 0; avrpid's tools take at most "
                          "one integrator")
    return plant


def parse(text: str) -> Plant:
    """A plant file's text: one [plant] table."""
    document = config.read_toml(text)
    for key in document:
        if key != "plant":
            raise ConfigError(key, "unknown key; a plant file holds one [plant] table")
    if "plant" not in document:
        raise ConfigError("plant", "missing [plant] table; e.g. [plant] type = \"fopdt\", gain = 1.0, "
                          "time_constant = 0.5, dead_time = 0.1")
    return from_table(document["plant"])


def load(path: Path | str) -> Plant:
    return parse(config.read_file(Path(path)))
