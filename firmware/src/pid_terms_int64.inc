/*
 * pid_terms_int64.inc: the int64 arithmetic of the layouts with weights, the filter, back-calculation
 * or a 64-bit integral, for their C step and, without the kernel's features, their mode-change step
 * (pid.c's serves the others). P + D is limited to ±2^30, which changes no output: beyond that the
 * output is the limit by sign whatever the integral (within ±2^29 in the sum's units). Where c is 0 or a
 * filter follows D, P and D are formed in int32 and their sum limited exactly with limited_sum() (see
 * limited_terms()); with c and no filter, D may need 33 bits, so P + D is formed in int64. The integral
 * is formed in int64; a layout with PID_WIDE_INTEGRAL keeps it in 64 bits. Everything else is int32 with
 * the bounds noted. Compiled by pid.c once per layout; the names below are that layout's.
 */
#if !PID_KERNEL_LAYOUT && !PID_ASSEMBLY_STEP

#define proportional_term PID_LAYOUT_NAME(proportional_term)
#define proportional_derivative PID_LAYOUT_NAME(proportional_derivative)
#define integrate_increment PID_LAYOUT_NAME(integrate_increment)
#define integral_in_sum PID_LAYOUT_NAME(integral_in_sum)
#define filter_step PID_LAYOUT_NAME(filter_step)
#define limited_terms PID_LAYOUT_NAME(limited_terms)
#define proportional_int32 PID_LAYOUT_NAME(proportional_int32)
#define derivative_int32 PID_LAYOUT_NAME(derivative_int32)

/*
 * The filter's step towards target (within ±(2^30 − 1)); returns the filtered D term. The state,
 * derivative + derivative_fraction/2^16, is 16 bits finer than the sum, so a step of the filter that
 * moves it by less than one of the sum's units is not lost. With the state's distance to the target
 * d·2^16 − fraction, the step is floor((d·2^16 − fraction)·f / 2^16) = d·f − ceil(fraction·f / 2^16),
 * and d·f splits into floor(d·f / 2^16)·2^16 and its low 16 bits: all int32. The state moves part of
 * the way to the target, so it stays within ±(2^30 − 1) and |d| < 2^31.
 */
PID_INLINE int32_t filter_step(pid_state_t *state, int32_t target)
{
#if PID_DERIVATIVE_FILTER
    const pid_params_t *params = &state->params;
    int32_t distance = target - state->derivative;
    uint16_t fraction = state->derivative_fraction;
    /* The low half of d·f, formed unsigned: two uint16_t operands would promote to a signed 32-bit int
     * and overflow there. */
    uint16_t product_low = (uint16_t)((uint32_t)(uint16_t)(uint32_t)distance * params->filter_factor);
    uint16_t taken = (uint16_t)(((uint32_t)fraction * params->filter_factor + 0xFFFFu) >> 16);
    int32_t low = (int32_t)fraction + product_low - taken;
    int32_t moved;

    /* The state moves part of the way to the target, so the sum stays within ±(2^30 − 1). An analyser sees
     * the two ranges but not that relation: the sum is formed unsigned (defined for any operands) and kept
     * within [−2^30, 2^30), which changes nothing and bounds the next distance below 2^31 all the same. */
    moved = (int32_t)((uint32_t)state->derivative +
                      (uint32_t)(scale_by_fraction(distance, params->filter_factor) + (low >> 16)));
    if (!PID_WITHIN_2_30(moved)) {
        moved = (moved < 0) ? -PID_DECISIVE : PID_DECISIVE - 1;
    }
    state->derivative = moved;
    state->derivative_fraction = (uint16_t)((uint32_t)low & 0xFFFFu);
    return state->derivative;
#else
    (void)state;
    return target;
#endif
}

/* The P term of the model at (setpoint, measurement), exactly: below 2^31 in magnitude. */
static int64_t proportional_term(const pid_params_t *params, int16_t setpoint, int16_t measurement)
{
    int64_t raw;

#if PID_SETPOINT_WEIGHT_P == PID_WEIGHT_FRACTION
    raw = (int64_t)multiply_factor(params->p_setpoint_factor, setpoint) - multiply_factor(params->p_factor, measurement);
#else
    if (PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ONE) {
        raw = multiply_factor(params->p_factor, (int32_t)setpoint - measurement);
    } else {
        raw = -(int64_t)multiply_factor(params->p_factor, measurement);
    }
#endif
    return PID_DIRECTION(raw) >> PID_P_SHIFT_IN(params);
}

/* P + D of the model, exactly, in int64, for a c of 1 or a fraction without a filter (limited_terms()
 * takes every other layout in int32); updates the input history. */
static int64_t proportional_derivative(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    const pid_params_t *params = &state->params;
    int64_t derivative = 0;

    if (!(state->flags & PID_FLAG_HAS_LAST)) {
#if PID_SETPOINT_WEIGHT_D != PID_WEIGHT_ZERO
        state->last_setpoint = setpoint;
#endif
        state->last_measurement = measurement;
        state->flags |= PID_FLAG_HAS_LAST;
    }
    if (PID_DERIVATIVE_ACTION) {
        /* Differences of int16 values are formed in int32: on AVR, int is 16 bits. */
        derivative = multiply_factor(params->d_factor, (int32_t)state->last_measurement - measurement);
#if PID_SETPOINT_WEIGHT_D == PID_WEIGHT_ONE
        derivative += multiply_factor(params->d_factor, (int32_t)setpoint - state->last_setpoint);
#elif PID_SETPOINT_WEIGHT_D == PID_WEIGHT_FRACTION
        derivative += multiply_factor(params->d_setpoint_factor, (int32_t)setpoint - state->last_setpoint);
#endif
        derivative = PID_DIRECTION(derivative) >> PID_D_SHIFT_IN(params);
    }
#if PID_SETPOINT_WEIGHT_D != PID_WEIGHT_ZERO
    state->last_setpoint = setpoint;
#endif
    state->last_measurement = measurement;
    return proportional_term(params, setpoint, measurement) + derivative;
}

/*
 * The P term for any b in int32: b·P·r − P·y is below 2^31 in magnitude (each product is a 15-bit
 * factor by a 16-bit input), so it and its negation are exact.
 */
PID_INLINE int32_t proportional_int32(const pid_params_t *params, pid_difference_t error, int16_t setpoint,
                                      int16_t measurement)
{
    if (PID_SETPOINT_WEIGHT_P == PID_WEIGHT_FRACTION) {
        int32_t raw = (int32_t)p_setpoint_factor_of(params) * setpoint - (int32_t)params->p_factor * measurement;

        return PID_DIRECTION(raw) >> PID_P_SHIFT_IN(params);
    }
    return kernel_proportional(params->p_factor, error, measurement, PID_P_SHIFT_IN(params),
                               PID_SETPOINT_WEIGHT_P == PID_WEIGHT_ZERO, PID_REVERSE_ACTING);
}

/*
 * The D term in int32 where the filter follows, which takes it limited to ±(2^30 − 1): with c, the sum
 * of two products below 2^31 each may need 33 bits, so it is shifted down as floor((a + b) / 2) =
 * (a >> 1) + (b >> 1) + (a & b & 1) and then by one bit less, which is exact; unshifted, limited_sum()
 * limits it exactly.
 */
PID_INLINE int32_t derivative_int32(const pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    const pid_params_t *params = &state->params;
    int32_t from_measurement = kernel_derivative(state, measurement, 0, PID_REVERSE_ACTING, PID_DERIVATIVE_ACTION);
    int16_t factor = PID_SETPOINT_WEIGHT_D == PID_WEIGHT_ONE ? params->d_factor : d_setpoint_factor_of(params);
    int16_t last = (state->flags & PID_FLAG_HAS_LAST) ? last_setpoint_of(state) : setpoint;
    int32_t from_setpoint;
    uint8_t shift = PID_D_SHIFT_IN(params);

    if (PID_SETPOINT_WEIGHT_D == PID_WEIGHT_ZERO || !PID_DERIVATIVE_ACTION) {
        return from_measurement >> shift;
    }
    from_setpoint = multiply_difference(factor, directed_difference(setpoint, last, PID_REVERSE_ACTING));
    if (shift == 0) {
        return limited_sum(from_measurement, from_setpoint);
    }
    return ((from_measurement >> 1) + (from_setpoint >> 1) +
            (int32_t)((uint32_t)from_measurement & (uint32_t)from_setpoint & 1u)) >> (shift - 1);
}

/* P + D of the model limited to ±2^30 (which changes no output); updates the filter and the input
 * history. In int32 wherever D fits it: c = 0, or a filter, which limits D first. */
PID_NOINLINE static int32_t limited_terms(pid_state_t *state, int16_t setpoint, int16_t measurement)
{
    if (PID_SETPOINT_WEIGHT_D == PID_WEIGHT_ZERO || PID_DERIVATIVE_FILTER) {
        const pid_params_t *params = &state->params;
        pid_difference_t error = directed_difference(setpoint, measurement, PID_REVERSE_ACTING);
        int32_t derivative = derivative_int32(state, setpoint, measurement);

        if (PID_DERIVATIVE_FILTER) {
            derivative = filter_step(state, clamp_int32(derivative, 1 - PID_DECISIVE, PID_DECISIVE - 1));
        }
        if (PID_SETPOINT_WEIGHT_D != PID_WEIGHT_ZERO) {
            set_last_setpoint(state, setpoint);
        }
        state->last_measurement = measurement;
        state->flags |= PID_FLAG_HAS_LAST;
        return limited_sum(proportional_int32(params, error, setpoint, measurement), derivative);
    }
    return (int32_t)clamp_int64(proportional_derivative(state, setpoint, measurement), -PID_DECISIVE, PID_DECISIVE);
}

/* clamp(integral + increment, limits) for |increment| < 2^31; int32 for a 32-bit integral. */
PID_INLINE void integrate_increment(pid_state_t *state, int32_t increment)
{
    if (PID_WIDE_INTEGRAL) {
        settle_integral(state, wide_integral_of(state) + increment);
    } else {
        state->integral = integrate(&state->params, state->integral, increment);
    }
}

/* floor(integral / 2^PID_INTEGRAL_SHIFT_DOWN): within ±2^29, the limits in the sum's units. */
PID_INLINE int32_t integral_in_sum(const pid_state_t *state)
{
#if PID_WIDE_INTEGRAL && !PID_FIXED_SCALING
    /* Within ±2^29, since the integral is within its limits scaled by this shift, so the narrowing is
     * exact. An analyser does not relate the limits' shift to this one: the clamp, which changes nothing,
     * bounds the sum it goes into for it. */
    return clamp_int32((int32_t)(state->wide_integral >> PID_INTEGRAL_SHIFT_IN(&state->params)),
                       -PID_INTEGRAL_LIMIT, PID_INTEGRAL_LIMIT);
#elif PID_WIDE_INTEGRAL
    return (int32_t)(state->wide_integral >> PID_INTEGRAL_SHIFT_IN(&state->params));
#else
    return state->integral >> PID_INTEGRAL_SHIFT_IN(&state->params);
#endif
}

#endif /* !PID_KERNEL_LAYOUT && !PID_ASSEMBLY_STEP */
