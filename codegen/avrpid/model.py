"""Executable specification of firmware/src/pid.c, in exact integer arithmetic.

Python integers do not overflow, so this states what the controller computes
without any of the tricks the C needs to compute it in int32. The C must
equal this bit for bit, on the host and on AVR; the tests check that.

Numbers are fixed point. The sum of the terms, ``total``, is in units of
2^-F output counts (F = ``Layout.sum_shift``). Each factor has its own scale:
the P and D products are shifted down by any number of bits into ``total``, and
the integral (kept in output units, 2^-(F + integral_shift_down) counts, in 64
bits with ``wide_integral``) likewise. The generator picks the shifts so that
every factor keeps at least 12 significant bits; with F = 7 and no shifts this
is AVR221's scaling.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Literal

FACTOR_MAX = 32767
UNIT_FRACTION_MAX = 65535  # filter and tracking factors: value / 65536
#: |integral limits| are at most 2^29 (PID_INTEGRAL_LIMIT): what keeps int32 arithmetic exact.
INTEGRAL_LIMIT = 1 << 29
#: A term beyond this (2^30) outweighs any integral, so the output is the limit by its sign.
DECISIVE_MAGNITUDE = 1 << 30
SUM_SHIFT_MAX = 13
#: The P and D products are below 2^31: a shift beyond 30 would leave only their sign.
TERM_SHIFT_MAX = 30
#: A 64-bit integral holds 2^29·2^32 with room to add an increment below 2^31.
INTEGRAL_SHIFT_DOWN_MAX = 32
#: Fractional bits the derivative filter's state keeps beyond the sum's.
FILTER_FRACTION_BITS = 16
#: The shifts the assembly kernel assembles as byte moves.
BYTE_SHIFTS = (0, 8, 16)
#: The integral shifts of a 64-bit integral that the assembly kernel runs: the integral then fits 48
#: bits, and its share of the sum is whole bytes of it.
WIDE_KERNEL_SHIFTS = (8, 16)

#: A 32-bit integral's shift and the sum's together: the integral's units stay within what int32 holds
#: of the output range, and the shifts of its manual and retune updates stay defined.
NARROW_INTEGRAL_SHIFT_MAX = 29
#: pid_set_params()'s results.
PID_OK = 0
PID_ERROR_SCALING = -1

Weight = Literal["zero", "one", "fraction"]


def clamp(value: int, low: int, high: int) -> int:
    return max(low, min(high, value))


def rescale(value: int, shift: int) -> int:
    """value·2^shift, floored where shift < 0: a quantity moved into units 2^shift times finer."""
    return value << shift if shift >= 0 else value >> -shift


@dataclass(frozen=True)
class Scaling:
    """How a controller's factors are scaled (pid_scaling_t): the sum is in 2^-sum_shift output counts, the
    P and D products are shifted down into it, and the integral is integral_shift_down bits finer."""

    sum_shift: int = 7  # F
    p_shift_down: int = 0
    d_shift_down: int = 0
    integral_shift_down: int = 0

    def normalised(self, wide_integral: bool) -> Scaling:
        """What pid_init() keeps of any four shift bytes: each within its range, and a 32-bit integral's with
        the sum's at most NARROW_INTEGRAL_SHIFT_MAX."""
        def within(value: int, high: int) -> int:
            return clamp(value, 0, high)

        sum_shift = within(self.sum_shift, SUM_SHIFT_MAX)
        integral_max = INTEGRAL_SHIFT_DOWN_MAX if wide_integral else NARROW_INTEGRAL_SHIFT_MAX - sum_shift
        return Scaling(sum_shift, within(self.p_shift_down, TERM_SHIFT_MAX), within(self.d_shift_down, TERM_SHIFT_MAX),
                       within(self.integral_shift_down, integral_max))

    @property
    def integral_shift(self) -> int:
        """Fractional bits of the integral: it is in units of 2^-integral_shift output counts."""
        return self.sum_shift + self.integral_shift_down


@dataclass(frozen=True)
class Layout:
    """The compile-time shape of the controller: the PID_* feature macros of pid_config.h.

    With ``fixed_scaling`` the shifts are the layout's own, compiled in (the assembly kernel needs them so,
    and the C folds them), and a controller's parameters cannot change them; without it, each
    controller's scaling is run-time data in its parameters (PidParams.scaling), and the shifts here are
    only its default.
    """

    sum_shift: int = 7  # F
    p_shift_down: int = 0  # bits, 0..TERM_SHIFT_MAX
    d_shift_down: int = 0  # bits, 0..TERM_SHIFT_MAX
    integral_shift_down: int = 0  # bits, 0..INTEGRAL_SHIFT_DOWN_MAX
    #: The integral in 64 bits (its limits then in the sum's units, 2^-F counts): for integrals finer
    #: than int32 can hold over the output range.
    wide_integral: bool = False
    reverse: bool = False
    setpoint_weight_p: Weight = "one"  # b
    setpoint_weight_d: Weight = "zero"  # c
    derivative_filter: bool = False
    back_calculation: bool = False
    integral_action: bool = True  # False: the I stage is not compiled and i_factor is kept at 0
    derivative_action: bool = True  # False: the D stage is not compiled and d_factor is kept at 0
    fixed_scaling: bool = True  # False: the scaling is each controller's, in its parameters

    def __post_init__(self) -> None:
        if not 0 <= self.sum_shift <= SUM_SHIFT_MAX:
            raise ValueError(f"sum_shift {self.sum_shift} outside 0..{SUM_SHIFT_MAX}")
        if not (0 <= self.p_shift_down <= TERM_SHIFT_MAX and 0 <= self.d_shift_down <= TERM_SHIFT_MAX):
            raise ValueError(f"p_shift_down and d_shift_down must be 0..{TERM_SHIFT_MAX}")
        if not 0 <= self.integral_shift_down <= INTEGRAL_SHIFT_DOWN_MAX:
            raise ValueError(f"integral_shift_down must be 0..{INTEGRAL_SHIFT_DOWN_MAX}")
        if not self.wide_integral and self.sum_shift + self.integral_shift_down > NARROW_INTEGRAL_SHIFT_MAX:
            raise ValueError(f"a 32-bit integral's shift and the sum's add up to at most {NARROW_INTEGRAL_SHIFT_MAX}")

    @property
    def integral_shift(self) -> int:
        """Fractional bits of the integral: it is in units of 2^-integral_shift output counts."""
        return self.sum_shift + self.integral_shift_down

    @property
    def scaling(self) -> Scaling:
        return Scaling(self.sum_shift, self.p_shift_down, self.d_shift_down, self.integral_shift_down)

    @property
    def features(self) -> Layout:
        """The layout without its scaling: what controllers of one feature set have in common."""
        return replace(self, sum_shift=0, p_shift_down=0, d_shift_down=0, integral_shift_down=0, fixed_scaling=False)

    @property
    def runs_assembly_kernel(self) -> bool:
        """Whether AVR cores use pid_step_avr.S for this layout (pid_internal.h decides the same)."""
        return self.fixed_scaling and self.kernel_features and self.kernel_shifts

    @property
    def kernel_shifts(self) -> bool:
        """Whole-byte term shifts, and an integral shift the kernel assembles for the integral's width."""
        if not {self.p_shift_down, self.d_shift_down} <= set(BYTE_SHIFTS):
            return False
        if self.wide_integral:
            return self.integral_action and self.integral_shift_down in WIDE_KERNEL_SHIFTS
        return self.integral_shift_down in BYTE_SHIFTS

    @property
    def kernel_features(self) -> bool:
        """b of 0 or 1, c = 0, no filter, clamping: what the kernel, the int32 C and the shared
        mode-change step cover (pid_internal.h's PID_KERNEL_FEATURES)."""
        return (self.setpoint_weight_p in ("one", "zero") and self.setpoint_weight_d == "zero"
                and not self.derivative_filter and not self.back_calculation)


#: The fields of PidParams that are gains (the rest are limits): what a change's step takes from the old ones.
GAIN_FIELDS = ("p_factor", "i_factor", "d_factor", "p_setpoint_factor", "d_setpoint_factor", "filter_factor",
               "tracking_factor")


@dataclass(frozen=True)
class PidParams:
    """Mirror of pid_params_t; the last four fields exist only in layouts that use them."""

    p_factor: int
    i_factor: int
    d_factor: int
    output_min: int
    output_max: int
    integral_min: int
    integral_max: int
    p_setpoint_factor: int = 0  # round(b·p_factor), with setpoint_weight_p == "fraction"
    d_setpoint_factor: int = 0  # round(c·d_factor), with setpoint_weight_d == "fraction"
    filter_factor: int = 0  # round(65536·T/(T + Td/N)), with derivative_filter
    tracking_factor: int = 0  # round(65536·T/Tt), with back_calculation
    #: The controller's scaling, where its layout's is not fixed; None stands for the layout's shifts.
    scaling: Scaling | None = None

    def normalised(self) -> PidParams:
        """What pid_init() keeps: factors in range, limits made consistent."""
        integral_min = clamp(self.integral_min, -INTEGRAL_LIMIT, INTEGRAL_LIMIT)
        return PidParams(
            clamp(self.p_factor, 0, FACTOR_MAX),
            clamp(self.i_factor, 0, FACTOR_MAX),
            clamp(self.d_factor, 0, FACTOR_MAX),
            self.output_min,
            max(self.output_max, self.output_min),
            integral_min,
            clamp(self.integral_max, integral_min, INTEGRAL_LIMIT),
            clamp(self.p_setpoint_factor, 0, FACTOR_MAX),
            clamp(self.d_setpoint_factor, 0, FACTOR_MAX),
            clamp(self.filter_factor, 0, UNIT_FRACTION_MAX),
            clamp(self.tracking_factor, 0, UNIT_FRACTION_MAX),
            self.scaling,
        )


@dataclass
class Pid:
    """pid_state_t with pid_init() as the constructor."""

    layout: Layout
    params: PidParams
    integral: int = 0
    derivative: int = 0  # the filtered derivative term, with derivative_filter, FILTER_FRACTION_BITS finer
    last_setpoint: int | None = None  # None until the first step
    last_measurement: int = 0
    manual_output: int | None = None  # None in automatic mode
    saturation: int = 0  # +1 / −1: the last automatic output was clamped at the upper / lower limit
    retune_from: PidParams | None = None  # the gains before pid_set_params(), until the next step
    retune_scaling: Scaling | None = None  # their scaling, in which the integral and the filter stay till then
    scaling: Scaling = field(default=Scaling(), repr=False)  # the scaling in force
    _thresholds: tuple[int, int] = field(default=(0, 0), repr=False)

    def __post_init__(self) -> None:
        self._adopt(self.params)
        self.integral = self._clamp_integral(0)

    def scaling_of(self, params: PidParams) -> Scaling:
        """The scaling ``params`` run with: the layout's where it is fixed, else theirs, normalised."""
        layout = self.layout
        if layout.fixed_scaling or params.scaling is None:
            return layout.scaling.normalised(layout.wide_integral)
        return params.scaling.normalised(layout.wide_integral)

    def _adopt(self, params: PidParams) -> None:
        self.scaling = self.scaling_of(params)
        params = params.normalised()
        if not self.layout.integral_action:
            params = replace(params, i_factor=0)
        if not self.layout.derivative_action:
            params = replace(params, d_factor=0, d_setpoint_factor=0)
        self.params = params
        shift = self.scaling.sum_shift
        half = (1 << shift) >> 1
        # Totals below the first round under output_min, totals from the second on over output_max.
        self._thresholds = ((self.params.output_min << shift) - half, ((self.params.output_max + 1) << shift) - half)

    def _clamp_integral(self, value: int) -> int:
        low, high = self.params.integral_min, self.params.integral_max
        if self.layout.wide_integral:
            low, high = low << self.scaling.integral_shift_down, high << self.scaling.integral_shift_down
        return clamp(value, low, high)

    def _sign(self) -> int:
        return -1 if self.layout.reverse else 1

    def _proportional(self, params: PidParams, setpoint: int, measurement: int) -> int:
        weight = self.layout.setpoint_weight_p
        setpoint_factor = {"one": params.p_factor, "zero": 0, "fraction": params.p_setpoint_factor}[weight]
        raw = self._sign() * (setpoint_factor * setpoint - params.p_factor * measurement)
        return raw >> self.scaling.p_shift_down

    def step(self, setpoint: int, measurement: int) -> int:
        """pid_step(): inputs are int16, the result is within the output limits."""
        if self.retune_from is not None:
            old, new = self.retune_from, self.params
            old_scaling, self.retune_from, self.retune_scaling = self.retune_scaling or self.scaling, None, None
            if old_scaling != self.scaling:
                if self.manual_output is None:
                    return self._change_scaling(old, old_scaling, setpoint, measurement)
                self._move_history(old_scaling)
            if self.manual_output is None:
                # The step of a change: the old gains within the new limits; then the integral takes over
                # the change of the P term at these inputs, and the new gains act from the next step.
                self.params = replace(new, **{name: getattr(old, name) for name in GAIN_FIELDS})
                output = self.step(setpoint, measurement)
                self.params = new
                change = (self._proportional(old, setpoint, measurement)
                          - self._proportional(new, setpoint, measurement))
                self.integral = self._clamp_integral(self.integral + (change << self.scaling.integral_shift_down))
                return output
        layout, params, scaling = self.layout, self.params, self.scaling
        if self.last_setpoint is None:
            self.last_setpoint, self.last_measurement = setpoint, measurement
        error = self._sign() * (setpoint - measurement)
        weight = layout.setpoint_weight_d
        setpoint_factor = {"one": params.d_factor, "zero": 0, "fraction": params.d_setpoint_factor}[weight]
        derivative = self._sign() * (setpoint_factor * (setpoint - self.last_setpoint)
                                     + params.d_factor * (self.last_measurement - measurement))
        derivative >>= scaling.d_shift_down
        if layout.derivative_filter:
            # The state keeps 16 more fractional bits than the sum: at small T/(Td/N) a step of the
            # filter moves it by less than one unit of the sum, and would otherwise stall short of the target.
            target = clamp(derivative, 1 - DECISIVE_MAGNITUDE, DECISIVE_MAGNITUDE - 1) << FILTER_FRACTION_BITS
            self.derivative += ((target - self.derivative) * params.filter_factor) >> 16
            derivative = self.derivative >> FILTER_FRACTION_BITS
        proportional_derivative = self._proportional(params, setpoint, measurement) + derivative
        self.last_setpoint, self.last_measurement = setpoint, measurement

        shift = scaling.sum_shift
        if self.manual_output is not None:
            # Tracking: the integral that makes the automatic output equal the manual one.
            wanted = (self.manual_output << shift) - proportional_derivative
            self.integral = self._clamp_integral(wanted << scaling.integral_shift_down)
            self.saturation = 0
            return self.manual_output

        # Conditional integration: while the last output was held at a limit, an error that pushes
        # further that way is not integrated (back-calculation handles windup its own way instead).
        pushes_further = (self.saturation > 0 and error > 0) or (self.saturation < 0 and error < 0)
        if layout.back_calculation or not pushes_further:
            integral = self._clamp_integral(self.integral + params.i_factor * error)
        else:
            integral = self.integral
        total = proportional_derivative + (integral >> scaling.integral_shift_down)
        low, high = self._thresholds
        self.saturation = -1 if total < low else 1 if total >= high else 0
        output = clamp((total + ((1 << shift) >> 1)) >> shift, params.output_min, params.output_max)
        if layout.back_calculation:
            # P + D limited to ±2^30 gives the same output (beyond it the output is the limit anyway)
            # and keeps the excess within int32.
            limited = clamp(proportional_derivative, -DECISIVE_MAGNITUDE, DECISIVE_MAGNITUDE) + (
                integral >> scaling.integral_shift_down)
            excess = clamp(limited, params.output_min << shift, params.output_max << shift) - limited
            excess = clamp(excess, -DECISIVE_MAGNITUDE, DECISIVE_MAGNITUDE)
            correction = (excess * params.tracking_factor) >> 16
            integral = self._clamp_integral(integral + (correction << scaling.integral_shift_down))
        self.integral = integral
        return output

    def _move_history(self, old: Scaling) -> None:
        """The integral and the filter's state, held in ``old``'s units, into those of the scaling in force."""
        self.integral = self._clamp_integral(rescale(self.integral, self.scaling.integral_shift - old.integral_shift))
        limit = (DECISIVE_MAGNITUDE - 1) << FILTER_FRACTION_BITS
        self.derivative = clamp(rescale(self.derivative, self.scaling.sum_shift - old.sum_shift), -limit, limit)

    def _change_scaling(self, old: PidParams, old_scaling: Scaling, setpoint: int, measurement: int) -> int:
        """The step of a change of scaling: the old gains in their own scaling, within the new limits taken
        into its units (inwards), on a copy of the controller; then the integral and the filter's state move
        into the new units, and the integral takes over the P change, both P terms in the new sum's units."""
        new = self.params
        # The new integral limits in the old units: the sum's for a 64-bit integral, its own otherwise.
        shift = (old_scaling.sum_shift - self.scaling.sum_shift if self.layout.wide_integral
                 else old_scaling.integral_shift - self.scaling.integral_shift)
        view = replace(new, **{name: getattr(old, name) for name in GAIN_FIELDS},
                       integral_min=-rescale(-new.integral_min, shift), integral_max=rescale(new.integral_max, shift),
                       scaling=old_scaling)
        before = copy.copy(self)
        before._adopt(view)
        before.integral = before._clamp_integral(self.integral)
        output = before.step(setpoint, measurement)
        self.integral, self.derivative, self.saturation = before.integral, before.derivative, before.saturation
        self.last_setpoint, self.last_measurement = before.last_setpoint, before.last_measurement
        self._move_history(old_scaling)
        change = (rescale(before._proportional(before.params, setpoint, measurement),
                          self.scaling.sum_shift - old_scaling.sum_shift)
                  - self._proportional(new, setpoint, measurement))
        self.integral = self._clamp_integral(self.integral + (change << self.scaling.integral_shift_down))
        return output

    def reset_integrator(self) -> None:
        self.integral = self._clamp_integral(0)

    def set_manual(self, output: int) -> None:
        self.manual_output = clamp(output, self.params.output_min, self.params.output_max)

    def set_automatic(self) -> None:
        self.manual_output = None

    def set_params(self, params: PidParams) -> int:
        """pid_set_params(): the next step still uses the old gains (within the new limits), and then the
        integral absorbs the change of the P term at its inputs. Parameters of another scaling than the one
        in force (where they carry one) are refused with PID_ERROR_SCALING, and nothing changes."""
        own = params.scaling.normalised(self.layout.wide_integral) if params.scaling is not None else self.scaling
        if self.layout.fixed_scaling and own != self.scaling:
            return PID_ERROR_SCALING
        if self.retune_from is None:
            self.retune_from, self.retune_scaling = self.params, self.scaling
        self._adopt(params)
        if self.scaling == self.retune_scaling:
            # In the units in force; otherwise the step of the change takes the integral into them.
            self.integral = self._clamp_integral(self.integral)
        if self.manual_output is not None:
            self.manual_output = clamp(self.manual_output, self.params.output_min, self.params.output_max)
        return PID_OK


def run(layout: Layout, params: PidParams, samples: Iterable[tuple[int, int]]) -> list[int]:
    """Outputs of a freshly initialised controller over (setpoint, measurement) pairs."""
    controller = Pid(layout, params)
    return [controller.step(setpoint, measurement) for setpoint, measurement in samples]
