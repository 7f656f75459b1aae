/* skyscale's FMI wrapper core: see fmu_core.h. */
#include "fmu_core.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

const char *const FMU_LOG_CATEGORIES[FMU_N_LOG_CATEGORIES] = {
    "logStatusWarning", "logStatusError", "logEvents"};

static const char *const PHASE_NAMES[] = {"instantiated", "initialization mode",
                                          "step mode", "terminated", "error"};
static const char *const TYPE_NAMES[] = {"Real", "Integer", "Boolean"};

#define STATE_MAGIC 0x534b595346554d31ULL /* "SKYSFMU1" */

typedef struct {
    unsigned long long magic;
    unsigned long long n_vars;
    unsigned long long n_state;
    double phase;
    double time;
    /* then n_vars + n_state doubles */
} state_header;

static size_t payload_doubles(void) { return FMU_N_VARIABLES + MODEL_STATE_SIZE; }

static size_t state_bytes(void) {
    return sizeof(state_header) + payload_doubles() * sizeof(double);
}

static unsigned category_bit(const char *category) {
    for (unsigned k = 0; k < FMU_N_LOG_CATEGORIES; k++)
        if (strcmp(category, FMU_LOG_CATEGORIES[k]) == 0) return 1u << k;
    return 0;
}

void fmu_log(fmu_instance *inst, int status, const char *category,
             const char *format, ...) {
    if (inst == NULL || inst->deliver == NULL) return;
    if (!(inst->log_mask & category_bit(category))) return;
    char message[1024];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    inst->deliver(inst, status, category, message);
}

static void model_log(void *wrapper, int status, const char *category,
                      const char *message) {
    fmu_log((fmu_instance *)wrapper, status, category, "%s", message);
}

static int fail(fmu_instance *inst, const char *message) {
    fmu_log(inst, FMU_ERROR, "logStatusError", "%s", message);
    return FMU_ERROR;
}

static int in_phase(fmu_instance *inst, const char *function, unsigned allowed) {
    if (inst == NULL) return 0;
    if (allowed & (1u << inst->phase)) return 1;
    fmu_log(inst, FMU_ERROR, "logStatusError", "%s is not allowed in %s",
            function, PHASE_NAMES[inst->phase]);
    return 0;
}

#define IN(p) (1u << (p))

static void set_start_values(fmu_instance *inst) {
    memcpy(inst->vars, FMU_START, FMU_N_VARIABLES * sizeof(double));
    memset(inst->state, 0, MODEL_STATE_SIZE * sizeof(double));
    inst->time = 0.0;
}

fmu_instance *fmu_create(const char *name, const char *token, void *environment,
                         fmu_deliver deliver, const void *callbacks,
                         void *(*alloc)(size_t, size_t), void (*release)(void *),
                         int logging_on) {
    if (alloc == NULL || release == NULL) return NULL;
    fmu_instance probe; /* to log before the instance exists */
    memset(&probe, 0, sizeof probe);
    probe.name = (char *)(name ? name : "?");
    probe.environment = environment;
    probe.deliver = deliver;
    probe.callbacks = callbacks;
    probe.log_mask = 3u;
    if (token == NULL || strcmp(token, FMU_INSTANTIATION_TOKEN) != 0) {
        fmu_log(&probe, FMU_ERROR, "logStatusError",
                "instantiation token %s does not match this FMU's %s",
                token ? token : "(null)", FMU_INSTANTIATION_TOKEN);
        return NULL;
    }
    fmu_instance *inst = alloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    *inst = probe;
    inst->alloc = alloc;
    inst->release = release;
    const char *label = name ? name : "";
    inst->name = alloc(strlen(label) + 1, 1);
    inst->vars = alloc(FMU_N_VARIABLES ? FMU_N_VARIABLES : 1, sizeof(double));
    inst->state = alloc(MODEL_STATE_SIZE ? MODEL_STATE_SIZE : 1, sizeof(double));
    inst->work = alloc(MODEL_WORK_SIZE ? MODEL_WORK_SIZE : 1, sizeof(double));
    inst->iwork = alloc(MODEL_IWORK_SIZE ? MODEL_IWORK_SIZE : 1, sizeof(long long));
    if (!inst->name || !inst->vars || !inst->state || !inst->work || !inst->iwork) {
        fmu_log(&probe, FMU_ERROR, "logStatusError", "%s", "out of memory");
        fmu_destroy(inst);
        return NULL;
    }
    memcpy(inst->name, label, strlen(label) + 1);
    inst->logging_on = logging_on;
    inst->log_mask = logging_on ? 7u : 3u; /* warnings and errors always */
    inst->phase = PHASE_INSTANTIATED;
    inst->model.vars = inst->vars;
    inst->model.state = inst->state;
    inst->model.work = inst->work;
    inst->model.iwork = inst->iwork;
    inst->model.log = model_log;
    inst->model.wrapper = inst;
    set_start_values(inst);
    return inst;
}

void fmu_destroy(fmu_instance *inst) {
    if (inst == NULL) return;
    void (*release)(void *) = inst->release;
    release(inst->name);
    release(inst->vars);
    release(inst->state);
    release(inst->work);
    release(inst->iwork);
    release(inst);
}

int fmu_set_debug_logging(fmu_instance *inst, int on, size_t n,
                          const char *const categories[]) {
    if (inst == NULL) return FMU_ERROR;
    inst->logging_on = on;
    if (n == 0) {
        inst->log_mask = on ? 7u : 3u;
        return FMU_OK;
    }
    unsigned mask = 0;
    for (size_t k = 0; k < n; k++) {
        unsigned bit = categories && categories[k] ? category_bit(categories[k]) : 0;
        if (bit == 0) {
            fmu_log(inst, FMU_ERROR, "logStatusError", "unknown log category %s",
                    categories && categories[k] ? categories[k] : "(null)");
            return FMU_ERROR;
        }
        mask |= bit;
    }
    inst->log_mask = on ? (inst->log_mask | mask) : (inst->log_mask & ~mask);
    return FMU_OK;
}

int fmu_enter_initialization(fmu_instance *inst, double start_time) {
    if (!in_phase(inst, "enterInitializationMode", IN(PHASE_INSTANTIATED)))
        return FMU_ERROR;
    if (!isfinite(start_time)) {
        fmu_log(inst, FMU_ERROR, "logStatusError", "start time %g s is not finite",
                start_time);
        return FMU_ERROR;
    }
    inst->time = start_time;
    inst->phase = PHASE_INITIALIZATION;
    return FMU_OK;
}

int fmu_exit_initialization(fmu_instance *inst) {
    if (!in_phase(inst, "exitInitializationMode", IN(PHASE_INITIALIZATION)))
        return FMU_ERROR;
    int status = model_init(&inst->model, inst->time);
    if (status >= FMU_ERROR) {
        inst->phase = PHASE_ERROR;
        return status;
    }
    inst->phase = PHASE_STEP;
    return status;
}

int fmu_do_step(fmu_instance *inst, double t, double h) {
    if (!in_phase(inst, "doStep", IN(PHASE_STEP))) return FMU_ERROR;
    if (!isfinite(t) || !isfinite(h) || h < 0.0) {
        fmu_log(inst, FMU_ERROR, "logStatusError",
                "doStep(t = %g s, h = %g s): t must be finite and h finite and >= 0",
                t, h);
        return FMU_ERROR;
    }
    int status = model_step(&inst->model, t, h);
    if (status >= FMU_ERROR) {
        inst->phase = PHASE_ERROR;
        return status;
    }
    inst->time = t + h;
    return status;
}

int fmu_terminate(fmu_instance *inst) {
    if (!in_phase(inst, "terminate", IN(PHASE_STEP) | IN(PHASE_INITIALIZATION)))
        return FMU_ERROR;
    inst->phase = PHASE_TERMINATED;
    return FMU_OK;
}

int fmu_reset(fmu_instance *inst) {
    if (inst == NULL) return FMU_ERROR;
    set_start_values(inst);
    inst->phase = PHASE_INSTANTIATED;
    return FMU_OK;
}

static int check_reference(fmu_instance *inst, unsigned vr, int type) {
    if (vr >= FMU_N_VARIABLES) {
        fmu_log(inst, FMU_ERROR, "logStatusError",
                "value reference %u does not exist (this FMU has %u variables)", vr,
                (unsigned)FMU_N_VARIABLES);
        return 0;
    }
    if (FMU_TYPES[vr] != type) {
        fmu_log(inst, FMU_ERROR, "logStatusError",
                "%s is a %s variable, not %s", FMU_NAMES[vr],
                TYPE_NAMES[FMU_TYPES[vr]], TYPE_NAMES[type]);
        return 0;
    }
    return 1;
}

int fmu_get(fmu_instance *inst, const unsigned vr[], size_t n, int type,
            double values[]) {
    if (inst == NULL) return FMU_ERROR;
    if (n > 0 && (vr == NULL || values == NULL))
        return fail(inst, "get: null value reference or value array");
    for (size_t k = 0; k < n; k++) {
        if (!check_reference(inst, vr[k], type)) return FMU_ERROR;
        values[k] = FMU_CAUSALITIES[vr[k]] == FMU_INDEPENDENT ? inst->time
                                                               : inst->vars[vr[k]];
    }
    return FMU_OK;
}

int fmu_set(fmu_instance *inst, const unsigned vr[], size_t n, int type,
            const double values[]) {
    if (inst == NULL) return FMU_ERROR;
    if (n > 0 && (vr == NULL || values == NULL))
        return fail(inst, "set: null value reference or value array");
    for (size_t k = 0; k < n; k++) {
        unsigned r = vr[k];
        if (!check_reference(inst, r, type)) return FMU_ERROR;
        int causality = FMU_CAUSALITIES[r];
        unsigned allowed = causality == FMU_PARAMETER
                               ? IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION)
                           : causality == FMU_INPUT
                               ? IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION) |
                                     IN(PHASE_STEP)
                               : 0u;
        if (!(allowed & (1u << inst->phase))) {
            fmu_log(inst, FMU_ERROR, "logStatusError",
                    allowed ? "%s cannot be set in %s (a fixed parameter: set it "
                              "before exitInitializationMode)"
                            : "%s cannot be set (it is an output)%s",
                    FMU_NAMES[r], allowed ? PHASE_NAMES[inst->phase] : "");
            return FMU_ERROR;
        }
        if (causality == FMU_PARAMETER && !isfinite(values[k])) {
            fmu_log(inst, FMU_ERROR, "logStatusError",
                    "parameter %s = %g is not finite", FMU_NAMES[r], values[k]);
            return FMU_ERROR;
        }
        inst->vars[r] = values[k];
    }
    return FMU_OK;
}

int fmu_get_state(fmu_instance *inst, void **state) {
    if (inst == NULL || state == NULL) return FMU_ERROR;
    if (!in_phase(inst, "getFMUState",
                  IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION) | IN(PHASE_STEP) |
                      IN(PHASE_TERMINATED)))
        return FMU_ERROR;
    state_header *copy = *state;
    if (copy == NULL) {
        copy = inst->alloc(1, state_bytes());
        if (copy == NULL) return fail(inst, "getFMUState: out of memory");
    } else if (copy->magic != STATE_MAGIC) {
        return fail(inst, "getFMUState: the state given is not this FMU's");
    }
    copy->magic = STATE_MAGIC;
    copy->n_vars = FMU_N_VARIABLES;
    copy->n_state = MODEL_STATE_SIZE;
    copy->phase = (double)inst->phase;
    copy->time = inst->time;
    double *data = (double *)(copy + 1);
    memcpy(data, inst->vars, FMU_N_VARIABLES * sizeof(double));
    memcpy(data + FMU_N_VARIABLES, inst->state, MODEL_STATE_SIZE * sizeof(double));
    *state = copy;
    return FMU_OK;
}

static int valid_state(fmu_instance *inst, const state_header *s) {
    if (s == NULL || s->magic != STATE_MAGIC || s->n_vars != FMU_N_VARIABLES ||
        s->n_state != MODEL_STATE_SIZE || !(s->phase >= 0.0 && s->phase <= 4.0)) {
        fmu_log(inst, FMU_ERROR, "logStatusError", "%s",
                "the FMU state given is not one of this FMU's");
        return 0;
    }
    return 1;
}

int fmu_set_state(fmu_instance *inst, const void *state) {
    if (inst == NULL) return FMU_ERROR;
    const state_header *s = state;
    if (!valid_state(inst, s)) return FMU_ERROR;
    const double *data = (const double *)(s + 1);
    memcpy(inst->vars, data, FMU_N_VARIABLES * sizeof(double));
    memcpy(inst->state, data + FMU_N_VARIABLES, MODEL_STATE_SIZE * sizeof(double));
    inst->phase = (fmu_phase)(int)s->phase;
    inst->time = s->time;
    return FMU_OK;
}

int fmu_free_state(fmu_instance *inst, void **state) {
    if (inst == NULL) return FMU_ERROR;
    if (state == NULL || *state == NULL) return FMU_OK;
    inst->release(*state);
    *state = NULL;
    return FMU_OK;
}

size_t fmu_serialized_size(const fmu_instance *inst) {
    (void)inst;
    return state_bytes();
}

int fmu_serialize(fmu_instance *inst, const void *state, unsigned char *out,
                  size_t size) {
    if (inst == NULL) return FMU_ERROR;
    if (!valid_state(inst, state)) return FMU_ERROR;
    if (out == NULL || size < state_bytes())
        return fail(inst, "serializeFMUState: the buffer is too small");
    memcpy(out, state, state_bytes());
    return FMU_OK;
}

int fmu_deserialize(fmu_instance *inst, const unsigned char *in, size_t size,
                    void **state) {
    if (inst == NULL || state == NULL) return FMU_ERROR;
    if (in == NULL || size != state_bytes())
        return fail(inst, "deSerializeFMUState: the data have the wrong size");
    state_header header;
    memcpy(&header, in, sizeof header);
    if (!valid_state(inst, &header)) return FMU_ERROR;
    void *copy = *state;
    if (copy == NULL) copy = inst->alloc(1, state_bytes());
    if (copy == NULL) return fail(inst, "deSerializeFMUState: out of memory");
    memcpy(copy, in, state_bytes());
    *state = copy;
    return FMU_OK;
}

int fmu_unsupported(fmu_instance *inst, const char *function) {
    fmu_log(inst, FMU_ERROR, "logStatusError",
            "%s is not supported by this co-simulation FMU", function);
    return FMU_ERROR;
}
