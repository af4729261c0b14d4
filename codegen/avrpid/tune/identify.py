"""avrpid identify: a plant model from a recorded step response or relay experiment.

The CSV has a header row naming the columns ``time`` (s), ``output`` (the controller output, counts)
and ``measurement`` (counts), in any order; other columns are ignored. Rows are samples, time increasing.

Step: the output steps once. The FOPDT K·e^(−Ls)/(Ts + 1) is fitted to the whole response by least
squares (scipy.optimize.least_squares), started from the two-point method (the 28.3 % and 63.2 % times:
T = 1.5·(t63 − t28), L = t63 − T).

Relay: the output switches between two levels in a relay feedback experiment. Pu is the mean period of
the stable cycles, a the mean half peak-to-peak of the measurement over them, and, for a relay of
amplitude d with hysteresis H, Ku = 4d/(π·√(a² − H²)), the describing function's estimate. A relay that
is asymmetric about the level the record starts at (where the plant is at rest) also gives the static
gain K = mean Δy / mean Δu over whole cycles, and with it the FOPDT through the point (Ku, Pu).

A relay experiment run on the device (pid_autotune.c) reports itself as one line starting ``AT1``
(docs/autotune.md); given that line, among any other text, Ku and Pu are the device's own exact values.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from typing import TextIO

import numpy as np
from scipy import optimize

from avrpid import autotune
from avrpid.gen.config import ConfigError

COLUMNS = ("time", "output", "measurement")
#: Fewer samples than this cannot show a response.
MINIMUM_ROWS = 10
#: The two-point method's levels of the step response: 1 − e^(−1/3) and 1 − e^(−1).
LOW_LEVEL, HIGH_LEVEL = 1 - math.exp(-1 / 3), 1 - math.exp(-1)
#: Relay cycles whose period is within this fraction of the median of the later cycles are stable.
STABLE_PERIOD = 0.02


@dataclass(frozen=True)
class Record:
    time: np.ndarray
    output: np.ndarray
    measurement: np.ndarray


def parse_csv(text: str) -> Record:
    """The three columns of a recorded experiment; ConfigError names the row or column at fault."""
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise ConfigError("header", f"the file is empty; give a header row naming {', '.join(COLUMNS)}")
    names = [name.strip().lower() for name in rows[0]]
    missing = [name for name in COLUMNS if name not in names]
    if missing:
        raise ConfigError("header", f"no column {', '.join(missing)}; the header row must name {', '.join(COLUMNS)} "
                          f"(it names {', '.join(names) or 'nothing'})")
    positions = [names.index(name) for name in COLUMNS]
    values = []
    for number, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        try:
            values.append([float(row[position]) for position in positions])
        except (ValueError, IndexError):
            raise ConfigError(f"row {number}", f"needs a number in each of {', '.join(COLUMNS)} "
                              f"(got {','.join(row)!r})") from None
        if not all(math.isfinite(value) for value in values[-1]):
            raise ConfigError(f"row {number}", "holds a value that is not finite")
    if len(values) < MINIMUM_ROWS:
        raise ConfigError("rows", f"{len(values)} samples; a response needs {MINIMUM_ROWS} or more")
    data = np.array(values)
    steps = np.diff(data[:, 0])
    if np.any(steps <= 0):
        row = int(np.argmax(steps <= 0)) + 3
        raise ConfigError(f"row {row}", "time does not increase; give the samples in time order")
    return Record(data[:, 0], data[:, 1], data[:, 2])


@dataclass(frozen=True)
class StepFit:
    gain: float
    time_constant: float
    dead_time: float
    baseline: float  # the measurement before the step
    step_time: float  # s: when the output stepped
    output_step: float  # counts
    rms_residual: float  # counts
    start: tuple[float, float, float]  # the two-point method's K, T, L

    def response(self, time: np.ndarray) -> np.ndarray:
        return _fopdt_step(time - self.step_time, self.gain * self.output_step, self.time_constant,
                           self.dead_time) + self.baseline


def _fopdt_step(elapsed: np.ndarray, size: float, time_constant: float, dead_time: float) -> np.ndarray:
    """K·Δu·(1 − e^(−(t − L)/T)) after the dead time, 0 before: exact for a held step."""
    late = np.maximum(elapsed - dead_time, 0.0)
    return size * -np.expm1(-late / time_constant)


def _crossing_time(time: np.ndarray, values: np.ndarray, level: float) -> float:
    """The first time ``values`` reaches ``level``, interpolated between samples."""
    index = int(np.argmax(values >= level))
    if index == 0:
        return float(time[0])
    fraction = (level - values[index - 1]) / (values[index] - values[index - 1])
    return float(time[index - 1] + fraction * (time[index] - time[index - 1]))


def fit_step(record: Record, progress: TextIO | None = None) -> StepFit:
    output, measurement, time = record.output, record.measurement, record.time
    changes = np.nonzero(np.diff(output))[0]
    if len(changes) != 1:
        raise ConfigError("output", f"steps {len(changes)} times; a step record has the output change exactly once "
                          "(for a relay experiment use --kind relay)")
    start = int(changes[0]) + 1
    output_step = float(output[start] - output[0])
    baseline = float(np.mean(measurement[:start]))
    tail = max(1, (len(time) - start) // 10)
    change = float(np.mean(measurement[-tail:])) - baseline
    if change == 0:
        raise ConfigError("measurement", "does not move after the output steps; record a longer response")
    step_time = float(time[start])
    # Two-point method on the normalised response (sign-free), as the fit's start.
    normalised = (measurement[start:] - baseline) / change
    after = time[start:] - step_time
    t28, t63 = _crossing_time(after, normalised, LOW_LEVEL), _crossing_time(after, normalised, HIGH_LEVEL)
    time_constant = max(1.5 * (t63 - t28), float(np.min(np.diff(time))))
    dead_time = max(t63 - time_constant, 0.0)
    gain = change / output_step
    if progress is not None:
        print(f"identify: two-point start K = {gain:.4g}, T = {time_constant:.4g} s, L = {dead_time:.4g} s; "
              f"fitting {len(time)} samples", file=progress)

    def residuals(parameters: np.ndarray) -> np.ndarray:
        k, tau, delay, level = parameters
        return _fopdt_step(time - step_time, k * output_step, tau, delay) + level - measurement

    span = float(time[-1] - time[0])
    result = optimize.least_squares(residuals, [gain, time_constant, dead_time, baseline],
                                    bounds=([-np.inf, 1e-9 * span, 0.0, -np.inf], [np.inf, 10 * span, span, np.inf]),
                                    x_scale=[abs(gain), time_constant, max(dead_time, time_constant / 10),
                                             max(abs(change), 1.0)])
    k, tau, delay, level = (float(value) for value in result.x)
    rms = float(np.sqrt(np.mean(result.fun**2)))
    return StepFit(k, tau, delay, level, step_time, output_step, rms, (gain, time_constant, dead_time))


@dataclass(frozen=True)
class RelayResult:
    ultimate_gain: float  # Ku
    ultimate_period: float  # Pu, s
    amplitude: float  # a: the measurement's half peak-to-peak, counts
    relay_amplitude: float  # d: half the output's peak-to-peak, counts
    hysteresis: float  # H, counts
    cycles: int  # stable cycles averaged
    gain: float | None = None  # K, from an asymmetric relay
    time_constant: float | None = None
    dead_time: float | None = None


def relay(record: Record, amplitude: float | None, hysteresis: float, progress: TextIO | None = None) -> RelayResult:
    output, measurement, time = record.output, record.measurement, record.time
    high, low = float(np.max(output)), float(np.min(output))
    if high == low:
        raise ConfigError("output", "never switches; a relay record has the output switching between two levels")
    levels = set(np.unique(output)) - {output[0]}
    if len(levels - {high, low}) > 0:
        raise ConfigError("output", f"takes {len(levels | {output[0]})} levels; a relay record has two (and "
                          "optionally the resting level it starts at)")
    relay_amplitude = (high - low) / 2 if amplitude is None else amplitude
    rising = np.nonzero((output[1:] == high) & (output[:-1] != high))[0] + 1
    if len(rising) < 4:
        raise ConfigError("rows", f"{max(len(rising) - 1, 0)} relay cycles; record at least 3, and more for "
                          "the oscillation to settle")
    periods = np.diff(time[rising])
    settled = float(np.median(periods[len(periods) // 2:]))
    stable = [index for index, period in enumerate(periods) if abs(period - settled) <= STABLE_PERIOD * settled]
    # The first cycles are the transient: take the run of stable cycles that ends the record.
    first = len(periods)
    while first > 0 and first - 1 in stable:
        first -= 1
    cycles = list(range(first, len(periods)))
    if len(cycles) < 2:
        raise ConfigError("rows", "the relay oscillation has not settled (its periods still change by more than "
                          f"{100 * STABLE_PERIOD:g} %); record more cycles")
    if progress is not None:
        print(f"identify: {len(cycles)} stable relay cycles of {len(periods)}", file=progress)
    ultimate_period = float(np.mean(periods[cycles]))
    halves = [(np.max(measurement[rising[i]:rising[i + 1]]) - np.min(measurement[rising[i]:rising[i + 1]])) / 2
              for i in cycles]
    oscillation = float(np.mean(halves))
    if oscillation <= hysteresis:
        raise ConfigError("--hysteresis", f"{hysteresis:g} counts is not below the oscillation's amplitude "
                          f"{oscillation:.4g} counts; give the relay's hysteresis in measurement counts")
    ultimate_gain = 4 * relay_amplitude / (math.pi * math.sqrt(oscillation**2 - hysteresis**2))
    result = RelayResult(ultimate_gain, ultimate_period, oscillation, relay_amplitude, hysteresis, len(cycles))

    rest = output[0]
    begin, end = rising[cycles[0]], rising[cycles[-1] + 1]
    mean_output = float(np.mean(output[begin:end])) - rest
    if rest in (high, low) or abs(mean_output) <= 0.01 * relay_amplitude:
        return result  # symmetric about the resting level (or no resting level): no static gain
    resting = np.nonzero(output != rest)[0][0]
    mean_measurement = float(np.mean(measurement[begin:end])) - float(np.mean(measurement[:max(resting, 1)]))
    gain = mean_measurement / mean_output
    product = abs(gain) * ultimate_gain
    if product <= 1:
        raise ConfigError("measurement", f"gives K·Ku = {product:.3g} <= 1, which no FOPDT has; the relay record "
                          "is too short or not at rest when it starts")
    frequency = 2 * math.pi / ultimate_period
    time_constant = math.sqrt(product**2 - 1) / frequency
    dead_time = (math.pi - math.atan(time_constant * frequency)) / frequency
    return RelayResult(ultimate_gain, ultimate_period, oscillation, relay_amplitude, hysteresis, len(cycles),
                       gain, time_constant, dead_time)


def report_line(text: str) -> str | None:
    """The device's report line (``AT1 ...``) in a serial log, or None where the text has none."""
    lines = [line.strip() for line in text.splitlines() if line.strip().startswith("AT1 ")]
    return lines[-1] if lines else None


def relay_report(line: str) -> RelayResult:
    """Ku and Pu from the device's report line; ConfigError where it is malformed or the tune did not finish."""
    try:
        report = autotune.parse_report(line)
    except ValueError as problem:
        raise ConfigError("report", f"{problem}; give the line the device printed, unchanged") from None
    if report.ku is None:
        raise ConfigError("report", f"the tune ended with status {report.status_name} "
                          f"({autotune.STATUS_MEANINGS[report.status]}), so it measured no Ku; see docs/autotune.md")
    amplitude = report.swing_sum / (2 * report.agreeing)
    return RelayResult(float(report.ku), report.ultimate_period, amplitude, float(report.amplitude),
                       float(report.hysteresis), report.agreeing)


def plot_step(record: Record, fit: StepFit, path: str) -> bool:
    """The fit over the data as a PNG; False (and nothing written) without matplotlib."""
    try:
        import matplotlib
    except ImportError:
        return False
    matplotlib.use("Agg")
    import matplotlib.pyplot as pyplot

    figure, axes = pyplot.subplots(figsize=(8, 4.5))
    axes.plot(record.time, record.measurement, ".", markersize=2, label="measurement")
    axes.plot(record.time, fit.response(record.time), "-", label=f"FOPDT fit (RMS residual {fit.rms_residual:.3g})")
    axes.set_xlabel("time (s)")
    axes.set_ylabel("counts")
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    pyplot.close(figure)
    return True
