/* The part of skyscale's FMI wrapper that FMI 2.0 and FMI 3.0 share: one
 * instance, its phase (the standard's state machine, reduced to what
 * co-simulation needs), variable access by value reference, one model step
 * per doStep, FMU state copies and their serialisation, and logging. The
 * thin bindings fmi2_api.c and fmi3_api.c translate the standard's calls
 * into these. Nothing here knows which model the FMU carries (fmu_model.h).
 */
#ifndef SKYSCALE_FMU_CORE_H
#define SKYSCALE_FMU_CORE_H

#include <stddef.h>

#include "fmu_model.h"

typedef enum {
    PHASE_INSTANTIATED = 0,
    PHASE_INITIALIZATION = 1,
    PHASE_STEP = 2,
    PHASE_TERMINATED = 3,
    PHASE_ERROR = 4
} fmu_phase;

struct fmu_instance;

/* How a binding delivers a message to its importer. */
typedef void (*fmu_deliver)(struct fmu_instance *inst, int status,
                            const char *category, const char *message);

typedef struct fmu_instance {
    char *name;
    void *environment; /* the importer's componentEnvironment / instanceEnvironment */
    fmu_deliver deliver;
    const void *callbacks; /* the binding's own callback struct, if any */
    void *(*alloc)(size_t count, size_t size);
    void (*release)(void *pointer);
    int logging_on;
    unsigned log_mask; /* bit k: the k-th of FMU_LOG_CATEGORIES enabled */
    fmu_phase phase;
    double time;
    double *vars;
    double *state;
    double *work;
    long long *iwork;
    fmu_model model;
} fmu_instance;

/* Log categories, in modelDescription order. */
#define FMU_N_LOG_CATEGORIES 3
extern const char *const FMU_LOG_CATEGORIES[FMU_N_LOG_CATEGORIES];

fmu_instance *fmu_create(const char *name, const char *token, void *environment,
                         fmu_deliver deliver, const void *callbacks,
                         void *(*alloc)(size_t, size_t), void (*release)(void *),
                         int logging_on);
void fmu_destroy(fmu_instance *inst);

/* Each returns an enum fmu_status; errors are logged with the reason. */
int fmu_set_debug_logging(fmu_instance *inst, int on, size_t n,
                          const char *const categories[]);
int fmu_enter_initialization(fmu_instance *inst, double start_time);
int fmu_exit_initialization(fmu_instance *inst);
int fmu_do_step(fmu_instance *inst, double t, double h);
int fmu_terminate(fmu_instance *inst);
int fmu_reset(fmu_instance *inst);

/* Variable access: `type` is the FMI type the caller's function is for. */
int fmu_get(fmu_instance *inst, const unsigned vr[], size_t n, int type,
            double values[]);
int fmu_set(fmu_instance *inst, const unsigned vr[], size_t n, int type,
            const double values[]);

/* FMU state: an opaque copy of everything an instance carries. */
int fmu_get_state(fmu_instance *inst, void **state);
int fmu_set_state(fmu_instance *inst, const void *state);
int fmu_free_state(fmu_instance *inst, void **state);
size_t fmu_serialized_size(const fmu_instance *inst);
int fmu_serialize(fmu_instance *inst, const void *state, unsigned char *out,
                  size_t size);
int fmu_deserialize(fmu_instance *inst, const unsigned char *in, size_t size,
                    void **state);

/* Log through the importer's callback, if logging is on for the category
 * (errors and warnings are always delivered). printf-style. */
void fmu_log(fmu_instance *inst, int status, const char *category,
             const char *format, ...);

/* For a function that cannot be used in this FMU (model exchange, clocks):
 * logs "<function> is not supported" and returns FMU_ERROR. */
int fmu_unsupported(fmu_instance *inst, const char *function);

#endif
