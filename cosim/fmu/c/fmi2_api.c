/* FMI 2.0 co-simulation binding of skyscale's wrapper core (fmu_core.h). */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_core.h"

#define CHUNK 64

static void deliver(fmu_instance *inst, int status, const char *category,
                    const char *message) {
    const fmi2CallbackFunctions *cb = inst->callbacks;
    if (cb != NULL && cb->logger != NULL)
        cb->logger(cb->componentEnvironment, inst->name, (fmi2Status)status, category,
                   "%s", message);
}

static void *default_alloc(size_t count, size_t size) { return calloc(count, size); }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                              fmi2String fmuGUID, fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) return NULL; /* the standard requires them */
    void *(*alloc)(size_t, size_t) =
        functions->allocateMemory ? functions->allocateMemory : default_alloc;
    void (*release)(void *) = functions->freeMemory ? functions->freeMemory : free;
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName,
                              fmi2Error, "logStatusError", "%s",
                              "this FMU supports co-simulation only");
        return NULL;
    }
    return fmu_create(instanceName, fmuGUID, functions->componentEnvironment,
                      deliver, functions, alloc, release, loggingOn);
}

void fmi2FreeInstance(fmi2Component c) { fmu_destroy(c); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn,
                               size_t nCategories, const fmi2String categories[]) {
    return (fmi2Status)fmu_set_debug_logging(c, loggingOn, nCategories, categories);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    fmu_instance *inst = c;
    if (inst == NULL) return fmi2Error;
    if (inst->phase != PHASE_INSTANTIATED) {
        fmu_log(inst, FMU_ERROR, "logStatusError", "%s",
                "fmi2SetupExperiment is allowed only after fmi2Instantiate or "
                "fmi2Reset");
        return fmi2Error;
    }
    inst->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    fmu_instance *inst = c;
    if (inst == NULL) return fmi2Error;
    return (fmi2Status)fmu_enter_initialization(inst, inst->time);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    return (fmi2Status)fmu_exit_initialization(c);
}

fmi2Status fmi2Terminate(fmi2Component c) { return (fmi2Status)fmu_terminate(c); }

fmi2Status fmi2Reset(fmi2Component c) { return (fmi2Status)fmu_reset(c); }

/* Getters and setters convert through a double buffer, CHUNK at a time. */
#define GETTER(NAME, CTYPE, KIND, CONVERT)                                          \
    fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,     \
                    CTYPE value[]) {                                                \
        double buffer[CHUNK];                                                       \
        for (size_t at = 0; at < nvr; at += CHUNK) {                                \
            size_t n = nvr - at < CHUNK ? nvr - at : CHUNK;                         \
            int status = fmu_get(c, vr + at, n, KIND, buffer);                      \
            if (status != FMU_OK) return (fmi2Status)status;                        \
            for (size_t k = 0; k < n; k++) value[at + k] = CONVERT(buffer[k]);      \
        }                                                                           \
        return c ? fmi2OK : fmi2Error;                                              \
    }

#define SETTER(NAME, CTYPE, KIND, CONVERT)                                          \
    fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,     \
                    const CTYPE value[]) {                                          \
        double buffer[CHUNK];                                                       \
        for (size_t at = 0; at < nvr; at += CHUNK) {                                \
            size_t n = nvr - at < CHUNK ? nvr - at : CHUNK;                         \
            if (value == NULL) return fmi2Error;                                    \
            for (size_t k = 0; k < n; k++) buffer[k] = CONVERT(value[at + k]);      \
            int status = fmu_set(c, vr + at, n, KIND, buffer);                      \
            if (status != FMU_OK) return (fmi2Status)status;                        \
        }                                                                           \
        return c ? fmi2OK : fmi2Error;                                              \
    }

#define AS_REAL(x) (x)
#define AS_INTEGER(x) ((fmi2Integer)(x))
#define AS_BOOLEAN(x) ((x) != 0.0 ? fmi2True : fmi2False)
#define FROM_INTEGER(x) ((double)(x))
#define FROM_BOOLEAN(x) ((x) ? 1.0 : 0.0)

GETTER(fmi2GetReal, fmi2Real, FMU_REAL, AS_REAL)
GETTER(fmi2GetInteger, fmi2Integer, FMU_INTEGER, AS_INTEGER)
GETTER(fmi2GetBoolean, fmi2Boolean, FMU_BOOLEAN, AS_BOOLEAN)
SETTER(fmi2SetReal, fmi2Real, FMU_REAL, AS_REAL)
SETTER(fmi2SetInteger, fmi2Integer, FMU_INTEGER, FROM_INTEGER)
SETTER(fmi2SetBoolean, fmi2Boolean, FMU_BOOLEAN, FROM_BOOLEAN)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)vr;
    (void)value;
    if (c == NULL) return fmi2Error;
    return nvr == 0 ? fmi2OK : (fmi2Status)fmu_unsupported(c, "String variables");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)vr;
    (void)value;
    if (c == NULL) return fmi2Error;
    return nvr == 0 ? fmi2OK : (fmi2Status)fmu_unsupported(c, "String variables");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    return (fmi2Status)fmu_get_state(c, state);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    return (fmi2Status)fmu_set_state(c, state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    return (fmi2Status)fmu_free_state(c, state);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state,
                                      size_t *size) {
    (void)state;
    if (c == NULL || size == NULL) return fmi2Error;
    *size = fmu_serialized_size(c);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state,
                                 fmi2Byte serializedState[], size_t size) {
    return (fmi2Status)fmu_serialize(c, state, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *state) {
    return (fmi2Status)fmu_deserialize(c, (const unsigned char *)serializedState, size,
                                       state);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c,
                                        const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return (fmi2Status)fmu_unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return (fmi2Status)fmu_unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return (fmi2Status)fmu_unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)fmu_do_step(c, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    /* steps are synchronous: there is never one to cancel */
    return (fmi2Status)fmu_unsupported(c, "fmi2CancelStep (steps are synchronous)");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    if (c == NULL || value == NULL) return fmi2Error;
    if (s != fmi2DoStepStatus) return fmi2Discard;
    *value = fmi2OK; /* a step is never pending */
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    fmu_instance *inst = c;
    if (inst == NULL || value == NULL) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = inst->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s,
                                fmi2Integer *value) {
    (void)s;
    (void)value;
    return c ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s,
                                fmi2Boolean *value) {
    if (c == NULL || value == NULL) return fmi2Error;
    if (s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False; /* the FMU never asks to end the simulation */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s,
                               fmi2String *value) {
    (void)s;
    (void)value;
    return c ? fmi2Discard : fmi2Error;
}
