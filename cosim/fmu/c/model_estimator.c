/* The online payload estimator as an FMU model (fmu_model.h).
 *
 * One doStep(t, h) is one call of skyscale_online_step, the C that CasADi
 * generates from the same function OnlineEstimator runs, on the inputs as
 * they are set, as the sample at time t. Then, from its output:
 *
 *  - mass, mass_std, com, com_std: the step's values where they are finite;
 *    where the step reports NaN (a component not determined yet, or just
 *    reset by a detected change) each holds its last finite value, starting
 *    from the prior (mass) and the grasp point (com = 0): no output is ever
 *    NaN, and identifiable[] says which components are determined;
 *  - mount_wrench, total_mass, total_com: skyscale_fmu_extras at this
 *    sample's q, v, a and base motion with the held payload (its centre of
 *    mass the known one if exported with one, else the estimate where it is
 *    determined and the grasp point where not); a flagged sample keeps them.
 *
 * A flagged sample (NaN/inf input, time not after the last sample, a
 * saturated reading, a non-unit quaternion) leaves the estimate as it was
 * and returns a Warning, logged with the variable or the reason.
 *
 * The layout constants (ESTIMATOR_*) come from the generated
 * estimator_layout.h, the CasADi functions from skyscale_step.c.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "estimator_layout.h"
#include "fmu_model.h"
#include "skyscale_step.h"

/* The model's own state: the step's state, then what the outputs hold. */
#define HELD_THETA (ESTIMATOR_STATE_SIZE)     /* 4: m, cx, cy, cz */
#define HELD_STD (ESTIMATOR_STATE_SIZE + 4)   /* 4 */
const size_t MODEL_STATE_SIZE = ESTIMATOR_STATE_SIZE + 8;

/* Scratch: CasADi work, then the step's input, next state and output. */
#define W_INPUT (ESTIMATOR_SZ_W)
#define W_NEXT (W_INPUT + ESTIMATOR_INPUT_SIZE)
#define W_OUTPUT (W_NEXT + ESTIMATOR_STATE_SIZE)
#define W_EXTRAS_IN (W_OUTPUT + ESTIMATOR_OUTPUT_SIZE) /* pi (10) */
#define W_EXTRAS_OUT (W_EXTRAS_IN + 10)                /* wrench 6, mass, com 3 */
const size_t MODEL_WORK_SIZE = W_EXTRAS_OUT + 10;
const size_t MODEL_IWORK_SIZE = ESTIMATOR_SZ_IW;

#define EVENT_NONFINITE 1
#define EVENT_TIME 2
#define EVENT_SATURATED 4
#define EVENT_QUATERNION 8
#define FLAGGED (EVENT_NONFINITE | EVENT_TIME | EVENT_SATURATED | EVENT_QUATERNION)

static const double *params(const fmu_model *m) { return m->vars + ESTIMATOR_VR_PARAMS; }

/* The initial state of skyscale_online_step (estimator.online_layout
 * .initial_state): pi = prior, P = diag(prior_std^2), t_change and
 * residual_rms NaN, everything else zero. */
static void initial_state(fmu_model *m) {
    const double *p = params(m);
    double *s = m->state;
    memset(s, 0, ESTIMATOR_STATE_SIZE * sizeof(double));
    for (int i = 0; i < 4; i++) {
        double std = p[ESTIMATOR_PAR_PRIOR_STD + i];
        s[ESTIMATOR_ST_PI + i] = p[ESTIMATOR_PAR_PRIOR + i];
        s[ESTIMATOR_ST_COVARIANCE + 5 * i] = std * std;
    }
    s[ESTIMATOR_ST_T_CHANGE] = NAN;
    s[ESTIMATOR_ST_RESIDUAL_RMS] = NAN;
}

static int known_com(const fmu_model *m) { return params(m)[ESTIMATOR_PAR_COM_KNOWN] > 0.5; }

/* Mount wrench and mass properties of arm plus held payload at the inputs. */
static void extras(fmu_model *m) {
    double *w = m->work, *v = m->vars, *pi = w + W_EXTRAS_IN, *out = w + W_EXTRAS_OUT;
    const double *held = m->state + HELD_THETA;
    memset(pi, 0, 10 * sizeof(double));
    pi[0] = held[0];
    for (int i = 0; i < 3; i++) pi[1 + i] = held[0] * held[1 + i];
    const double *arg[ESTIMATOR_EXTRAS_SZ_ARG] = {0};
    double *res[ESTIMATOR_EXTRAS_SZ_RES] = {0};
    const double *in = v + ESTIMATOR_VR_INPUTS;
    arg[0] = in;                                 /* q */
    arg[1] = in + 2 * ESTIMATOR_NQ;              /* v */
    arg[2] = in + 3 * ESTIMATOR_NQ;              /* a */
    arg[3] = in + 4 * ESTIMATOR_NQ;              /* base (13) */
    arg[4] = pi;
    res[0] = out;
    res[1] = out + 6;
    res[2] = out + 7;
    skyscale_fmu_extras(arg, res, m->iwork, w, 0);
    for (int i = 0; i < 6; i++) v[ESTIMATOR_VR_MOUNT_WRENCH + i] = out[i];
    v[ESTIMATOR_VR_TOTAL_MASS] = out[6];
    for (int i = 0; i < 3; i++) v[ESTIMATOR_VR_TOTAL_COM + i] = out[7 + i];
}

/* The outputs from the step's output vector and the held values. */
static void publish(fmu_model *m, const double *o) {
    double *v = m->vars, *held = m->state + HELD_THETA, *held_std = m->state + HELD_STD;
    const double *p = params(m);
    for (int i = 0; i < 4; i++) {
        if (isfinite(o[ESTIMATOR_OUT_THETA + i])) held[i] = o[ESTIMATOR_OUT_THETA + i];
        if (isfinite(o[ESTIMATOR_OUT_STD + i])) held_std[i] = o[ESTIMATOR_OUT_STD + i];
    }
    if (known_com(m))
        for (int i = 0; i < 3; i++) {
            held[1 + i] = p[ESTIMATOR_PAR_KNOWN_COM + i];
            held_std[1 + i] = 0.0;
        }
    v[ESTIMATOR_VR_MASS] = held[0];
    v[ESTIMATOR_VR_MASS_STD] = held_std[0];
    for (int i = 0; i < 3; i++) {
        v[ESTIMATOR_VR_COM + i] = held[1 + i];
        v[ESTIMATOR_VR_COM_STD + i] = held_std[1 + i];
    }
    v[ESTIMATOR_VR_VALID] = o[ESTIMATOR_OUT_VALID] > 0.5;
    v[ESTIMATOR_VR_SETTLED] = o[ESTIMATOR_OUT_SETTLED] > 0.5;
    for (int i = 0; i < 4; i++)
        v[ESTIMATOR_VR_IDENTIFIABLE + i] = o[ESTIMATOR_OUT_IDENTIFIABLE + i] > 0.5;
    v[ESTIMATOR_VR_EVENTS] = o[ESTIMATOR_OUT_EVENTS];
    v[ESTIMATOR_VR_TEST_RATIO] =
        isfinite(o[ESTIMATOR_OUT_TEST_RATIO]) ? o[ESTIMATOR_OUT_TEST_RATIO] : 0.0;
    v[ESTIMATOR_VR_N_ACCEPTED] = o[ESTIMATOR_OUT_N_ACCEPTED];
    v[ESTIMATOR_VR_N_REJECTED] = o[ESTIMATOR_OUT_N_REJECTED];
    v[ESTIMATOR_VR_N_FLAGGED] = o[ESTIMATOR_OUT_N_FLAGGED];
    v[ESTIMATOR_VR_N_CHANGES] = o[ESTIMATOR_OUT_N_CHANGES];
}

/* skyscale_online_step on the input at W_INPUT: the next state at W_NEXT,
 * the output at W_OUTPUT (the state itself is left as it was). */
static void call_step(fmu_model *m) {
    double *w = m->work;
    const double *arg[ESTIMATOR_STEP_SZ_ARG] = {0};
    double *res[ESTIMATOR_STEP_SZ_RES] = {0};
    arg[0] = m->state;
    arg[1] = w + W_INPUT;
    arg[2] = params(m);
    res[0] = w + W_NEXT;
    res[1] = w + W_OUTPUT;
    skyscale_online_step(arg, res, m->iwork, w, 0);
}

int model_init(fmu_model *m, double start_time) {
    (void)start_time;
    const double *p = params(m);
    double *held = m->state + HELD_THETA, *held_std = m->state + HELD_STD;
    initial_state(m);
    held[0] = p[ESTIMATOR_PAR_PRIOR];
    held_std[0] = p[ESTIMATOR_PAR_PRIOR_STD];
    for (int i = 0; i < 3; i++) {
        held[1 + i] = 0.0; /* the grasp point until determined */
        held_std[1 + i] = ESTIMATOR_UNKNOWN_COM_STD;
    }
    /* the step on NaN input is flagged: it reports the prior's outputs
     * (the next state, its flagged counter up, is not kept) */
    double *in = m->work + W_INPUT;
    for (int i = 0; i < ESTIMATOR_INPUT_SIZE; i++) in[i] = NAN;
    call_step(m);
    publish(m, m->work + W_OUTPUT);
    m->vars[ESTIMATOR_VR_N_FLAGGED] = 0.0;
    m->vars[ESTIMATOR_VR_EVENTS] = 0.0;
    int finite = 1;
    for (int i = 0; i < ESTIMATOR_INPUT_SIZE - 1; i++)
        finite = finite && isfinite(m->vars[ESTIMATOR_VR_INPUTS + i]);
    if (finite) extras(m);
    return FMU_OK;
}

static void warn_flagged(fmu_model *m, double t, int events) {
    char message[512];
    int at = snprintf(message, sizeof message, "sample at t = %.9g s flagged, estimate kept:", t);
    if (events & EVENT_NONFINITE) {
        int named = 0;
        for (int i = 0; i < ESTIMATOR_INPUT_SIZE - 1 && at < (int)sizeof message; i++) {
            int vr = ESTIMATOR_VR_INPUTS + i;
            if (isfinite(m->vars[vr])) continue;
            if (named++ < 4)
                at += snprintf(message + at, sizeof message - at, " %s = %g", FMU_NAMES[vr],
                               m->vars[vr]);
        }
        if (!isfinite(t) && at < (int)sizeof message)
            at += snprintf(message + at, sizeof message - at, " t = %g", t);
        if (named > 4 && at < (int)sizeof message)
            at += snprintf(message + at, sizeof message - at, " (and %d more)", named - 4);
    }
    if ((events & EVENT_TIME) && at < (int)sizeof message)
        at += snprintf(message + at, sizeof message - at,
                       " t is not after the last processed sample's");
    if ((events & EVENT_SATURATED) && at < (int)sizeof message)
        at += snprintf(message + at, sizeof message - at,
                       " a tau reading is at its saturation limit");
    if ((events & EVENT_QUATERNION) && at < (int)sizeof message)
        snprintf(message + at, sizeof message - at,
                 " base_quat is not a unit quaternion (x, y, z, w)");
    m->log(m->wrapper, FMU_WARNING, "logStatusWarning", message);
}

int model_step(fmu_model *m, double t, double h) {
    (void)h;
    double *in = m->work + W_INPUT;
    in[0] = t;
    memcpy(in + 1, m->vars + ESTIMATOR_VR_INPUTS,
           (ESTIMATOR_INPUT_SIZE - 1) * sizeof(double));
    call_step(m);
    memcpy(m->state, m->work + W_NEXT, ESTIMATOR_STATE_SIZE * sizeof(double));
    const double *o = m->work + W_OUTPUT;
    int events = (int)o[ESTIMATOR_OUT_EVENTS];
    publish(m, o);
    if (events & FLAGGED) {
        warn_flagged(m, t, events);
        return FMU_WARNING;
    }
    extras(m);
    if (events & ~FLAGGED) {
        char message[160];
        snprintf(message, sizeof message, "t = %.9g s: events %d (gated 32, change 64, "
                 "grasp 128, release 256)", t, events);
        m->log(m->wrapper, FMU_OK, "logEvents", message);
    }
    return FMU_OK;
}
