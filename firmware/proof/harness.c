/*
 * harness.c: the entry point of Frama-C's Eva over the portable C (invoke prove). Each value drawn
 * below stands for every value of its type, so what Eva proves of this program holds for every input.
 *
 * PROOF_LAYOUT k: pid_params_from_gains() of layout k takes gains of any bits (NaNs, infinities and
 * subnormals included); one controller of the layout is initialised with its result; then any sequence
 * of the library's calls on it follows, any number long, with any int16 inputs and parameters of any
 * bits: pid_step(), pid_set_manual(), pid_set_automatic(), pid_reset_integrator(), pid_init() again and
 * pid_set_params().
 */
#include "__fc_builtin.h"
#include "pid.h"

#define PROOF_PASTE(name, k) name##k
#define PROOF_EXPANDED_PASTE(name, k) PROOF_PASTE(name, k)
#define proof_init PROOF_EXPANDED_PASTE(pid_init_l, PROOF_LAYOUT)
#define proof_step PROOF_EXPANDED_PASTE(pid_step_l, PROOF_LAYOUT)
#define proof_set_params PROOF_EXPANDED_PASTE(pid_set_params_l, PROOF_LAYOUT)
#define proof_set_manual PROOF_EXPANDED_PASTE(pid_set_manual_l, PROOF_LAYOUT)
#define proof_params_from_gains PROOF_EXPANDED_PASTE(pid_params_from_gains_l, PROOF_LAYOUT)

/* Every bit pattern of an object at once. */
static void any_bytes(void *object, size_t size)
{
    Frama_C_make_unknown((char *)object, size);
}

static int16_t any_int16(void)
{
    return Frama_C_short_interval(INT16_MIN, INT16_MAX);
}

/*
 * Eva joins the states that reach one call site, and only those with a mode change pending hold its step
 * and the kept gains: a site for each kind of pending change keeps them from the others. (No do-while
 * around it: Eva would join the states at that loop's end.)
 */
#define PROOF_CALL(call)                           \
    if (!(state.flags & PID_FLAG_SPECIAL)) {       \
        call;                                      \
    } else if (!(state.flags & PID_FLAG_RETUNE)) { \
        call;                                      \
    } else {                                       \
        call;                                      \
    }

int main(void)
{
    pid_gains_t gains;
    pid_params_t params;
    pid_state_t state;

    /* The first parameters from pid_params_from_gains() of any gains; where it refuses, they stay as they
     * were, any bits, which pid_init() takes as well. */
    any_bytes(&gains, sizeof gains);
    any_bytes(&params, sizeof params);
    (void)proof_params_from_gains(&params, &gains);
    proof_init(&state, &params);
    /* Each call is followed by a split on the flags, so that states of different flags are never joined. */
    while (Frama_C_nondet(0, 1)) {
        switch (Frama_C_interval(0, 5)) {
        case 0:
            PROOF_CALL((void)proof_step(&state, any_int16(), any_int16()))
            /*@ split state.flags; */
            break;
        case 1:
            PROOF_CALL(proof_set_manual(&state, any_int16()))
            /*@ split state.flags; */
            break;
        case 2:
            PROOF_CALL(pid_set_automatic(&state))
            /*@ split state.flags; */
            break;
        case 3:
            PROOF_CALL(pid_reset_integrator(&state))
            /*@ split state.flags; */
            break;
        case 4:
            /* pid_init() again, on a state in use. */
            any_bytes(&params, sizeof params);
            PROOF_CALL(proof_init(&state, &params))
            /*@ split state.flags; */
            break;
        default:
            any_bytes(&params, sizeof params);
            PROOF_CALL((void)proof_set_params(&state, &params))
            /*@ split state.flags; */
            break;
        }
    }
    return 0;
}
