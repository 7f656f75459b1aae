/* FMI 3.0 co-simulation binding of skyscale's wrapper core (fmu_core.h).
 *
 * Every function of the standard is exported; those of model exchange,
 * scheduled execution, event mode, clocks and types this FMU has no
 * variables of return fmi3Error with a logged reason (or fmi3OK for an
 * empty request).
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_core.h"

#define CHUNK 64

typedef struct {
    fmi3LogMessageCallback log;
} fmi3_callbacks;

static void deliver(fmu_instance *inst, int status, const char *category,
                    const char *message) {
    const fmi3_callbacks *cb = inst->callbacks;
    if (cb != NULL && cb->log != NULL)
        cb->log(inst->environment, (fmi3Status)status, category, message);
}

/* The callbacks live with the instance: freed with it. */
static void *alloc_zeroed(size_t count, size_t size) { return calloc(count, size); }

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[]) {
    return (fmi3Status)fmu_set_debug_logging(instance, loggingOn, nCategories,
                                             categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath,
                                          fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "this FMU has no event mode (hasEventMode=\"false\")");
        return NULL;
    }
    fmi3_callbacks *cb = calloc(1, sizeof *cb);
    if (cb == NULL) return NULL;
    cb->log = logMessage;
    fmu_instance *inst = fmu_create(instanceName, instantiationToken,
                                    instanceEnvironment, deliver, cb, alloc_zeroed,
                                    free, loggingOn);
    if (inst == NULL) free(cb);
    return inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "this FMU supports co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    fmu_instance *inst = instance;
    if (inst == NULL) return;
    void *cb = (void *)inst->callbacks;
    fmu_destroy(inst);
    free(cb);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance,
                                       fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined,
                                       fmi3Float64 stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    return (fmi3Status)fmu_enter_initialization(instance, startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    return (fmi3Status)fmu_exit_initialization(instance);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    return (fmi3Status)fmu_unsupported(instance, "fmi3EnterEventMode");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    return (fmi3Status)fmu_terminate(instance);
}

fmi3Status fmi3Reset(fmi3Instance instance) { return (fmi3Status)fmu_reset(instance); }

#define GETTER(NAME, CTYPE, KIND, CONVERT)                                          \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference vr[],           \
                    size_t nvr, CTYPE values[], size_t nValues) {                   \
        if (instance == NULL) return fmi3Error;                                     \
        if (nValues != nvr)                                                         \
            return (fmi3Status)fmu_unsupported(instance, #NAME " of arrays");       \
        double buffer[CHUNK];                                                       \
        for (size_t at = 0; at < nvr; at += CHUNK) {                                \
            size_t n = nvr - at < CHUNK ? nvr - at : CHUNK;                         \
            int status = fmu_get(instance, vr + at, n, KIND, buffer);               \
            if (status != FMU_OK) return (fmi3Status)status;                        \
            for (size_t k = 0; k < n; k++) values[at + k] = CONVERT(buffer[k]);     \
        }                                                                           \
        return fmi3OK;                                                              \
    }

#define SETTER(NAME, CTYPE, KIND, CONVERT)                                          \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference vr[],           \
                    size_t nvr, const CTYPE values[], size_t nValues) {             \
        if (instance == NULL) return fmi3Error;                                     \
        if (nValues != nvr)                                                         \
            return (fmi3Status)fmu_unsupported(instance, #NAME " of arrays");       \
        double buffer[CHUNK];                                                       \
        for (size_t at = 0; at < nvr; at += CHUNK) {                                \
            size_t n = nvr - at < CHUNK ? nvr - at : CHUNK;                         \
            if (values == NULL) return fmi3Error;                                   \
            for (size_t k = 0; k < n; k++) buffer[k] = CONVERT(values[at + k]);     \
            int status = fmu_set(instance, vr + at, n, KIND, buffer);               \
            if (status != FMU_OK) return (fmi3Status)status;                        \
        }                                                                           \
        return fmi3OK;                                                              \
    }

/* Types the FMU has no variables of: an empty request is fine, any value
 * reference is an error naming it. */
#define NONE_GETTER(NAME, CTYPE)                                                    \
    fmi3Status NAME(fmi3Instance instance, const fmi3ValueReference vr[],           \
                    size_t nvr, CTYPE values[], size_t nValues) {                   \
        (void)values;                                                               \
        (void)nValues;                                                              \
        if (instance == NULL) return fmi3Error;                                     \
        if (nvr == 0) return fmi3OK;                                                \
        fmu_log(instance, FMU_ERROR, "logStatusError",                              \
                "value reference %u is not of the type " #NAME " reads", vr[0]);    \
        return fmi3Error;                                                           \
    }
#define NONE_SETTER(NAME, CTYPE) NONE_GETTER(NAME, const CTYPE)

#define AS_FLOAT64(x) (x)
#define AS_INT32(x) ((fmi3Int32)(x))
#define AS_BOOLEAN(x) ((x) != 0.0)
#define FROM_INT32(x) ((double)(x))
#define FROM_BOOLEAN(x) ((x) ? 1.0 : 0.0)

GETTER(fmi3GetFloat64, fmi3Float64, FMU_REAL, AS_FLOAT64)
GETTER(fmi3GetInt32, fmi3Int32, FMU_INTEGER, AS_INT32)
GETTER(fmi3GetBoolean, fmi3Boolean, FMU_BOOLEAN, AS_BOOLEAN)
SETTER(fmi3SetFloat64, fmi3Float64, FMU_REAL, AS_FLOAT64)
SETTER(fmi3SetInt32, fmi3Int32, FMU_INTEGER, FROM_INT32)
SETTER(fmi3SetBoolean, fmi3Boolean, FMU_BOOLEAN, FROM_BOOLEAN)

NONE_GETTER(fmi3GetFloat32, fmi3Float32)
NONE_GETTER(fmi3GetInt8, fmi3Int8)
NONE_GETTER(fmi3GetUInt8, fmi3UInt8)
NONE_GETTER(fmi3GetInt16, fmi3Int16)
NONE_GETTER(fmi3GetUInt16, fmi3UInt16)
NONE_GETTER(fmi3GetUInt32, fmi3UInt32)
NONE_GETTER(fmi3GetInt64, fmi3Int64)
NONE_GETTER(fmi3GetUInt64, fmi3UInt64)
NONE_GETTER(fmi3GetString, fmi3String)
NONE_SETTER(fmi3SetFloat32, fmi3Float32)
NONE_SETTER(fmi3SetInt8, fmi3Int8)
NONE_SETTER(fmi3SetUInt8, fmi3UInt8)
NONE_SETTER(fmi3SetInt16, fmi3Int16)
NONE_SETTER(fmi3SetUInt16, fmi3UInt16)
NONE_SETTER(fmi3SetUInt32, fmi3UInt32)
NONE_SETTER(fmi3SetInt64, fmi3Int64)
NONE_SETTER(fmi3SetUInt64, fmi3UInt64)
NONE_SETTER(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[],
                         size_t nvr, size_t valueSizes[], fmi3Binary values[],
                         size_t nValues) {
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    if (instance == NULL) return fmi3Error;
    return nvr == 0 ? fmi3OK : (fmi3Status)fmu_unsupported(instance, "Binary variables");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[],
                         size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    (void)valueSizes;
    (void)values;
    (void)nValues;
    if (instance == NULL) return fmi3Error;
    return nvr == 0 ? fmi3OK : (fmi3Status)fmu_unsupported(instance, "Binary variables");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[],
                        size_t nvr, fmi3Clock values[]) {
    (void)vr;
    (void)values;
    if (instance == NULL) return fmi3Error;
    return nvr == 0 ? fmi3OK : (fmi3Status)fmu_unsupported(instance, "Clocks");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[],
                        size_t nvr, const fmi3Clock values[]) {
    (void)vr;
    (void)values;
    if (instance == NULL) return fmi3Error;
    return nvr == 0 ? fmi3OK : (fmi3Status)fmu_unsupported(instance, "Clocks");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance,
                                               fmi3ValueReference vr,
                                               size_t *nDependencies) {
    (void)vr;
    (void)nDependencies;
    return (fmi3Status)fmu_unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance,
                                       fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return (fmi3Status)fmu_unsupported(instance, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return (fmi3Status)fmu_get_state(instance, FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    return (fmi3Status)fmu_set_state(instance, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    return (fmi3Status)fmu_free_state(instance, FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    (void)FMUState;
    if (instance == NULL || size == NULL) return fmi3Error;
    *size = fmu_serialized_size(instance);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    return (fmi3Status)fmu_serialize(instance, FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance,
                                   const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    return (fmi3Status)fmu_deserialize(instance, serializedState, size, FMUState);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference unknowns[],
                                        size_t nUnknowns,
                                        const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return (fmi3Status)fmu_unsupported(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance,
                                    const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[],
                                    size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return (fmi3Status)fmu_unsupported(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return (fmi3Status)fmu_unsupported(instance,
                                       "fmi3EnterConfigurationMode (no structural "
                                       "parameters)");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return (fmi3Status)fmu_unsupported(instance, "fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)vr;
    (void)nvr;
    (void)intervals;
    (void)qualifiers;
    return (fmi3Status)fmu_unsupported(instance, "Clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return (fmi3Status)fmu_unsupported(instance, "Clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, fmi3Float64 shifts[]) {
    (void)vr;
    (void)nvr;
    (void)shifts;
    return (fmi3Status)fmu_unsupported(instance, "Clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return (fmi3Status)fmu_unsupported(instance, "Clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[]) {
    (void)vr;
    (void)nvr;
    (void)intervals;
    return (fmi3Status)fmu_unsupported(instance, "Clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return (fmi3Status)fmu_unsupported(instance, "Clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, const fmi3Float64 shifts[]) {
    (void)vr;
    (void)nvr;
    (void)shifts;
    return (fmi3Status)fmu_unsupported(instance, "Clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return (fmi3Status)fmu_unsupported(instance, "Clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return (fmi3Status)fmu_unsupported(instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance,
                                    fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate;
    (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined;
    (void)nextEventTime;
    return (fmi3Status)fmu_unsupported(instance, "fmi3UpdateDiscreteStates");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return (fmi3Status)fmu_unsupported(instance, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance,
                                       fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    return (fmi3Status)fmu_unsupported(instance, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return (fmi3Status)fmu_unsupported(instance, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance,
                                   const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates;
    (void)nContinuousStates;
    return (fmi3Status)fmu_unsupported(instance, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance,
                                             fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives;
    (void)nContinuousStates;
    return (fmi3Status)fmu_unsupported(instance, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                  size_t nEventIndicators) {
    (void)eventIndicators;
    (void)nEventIndicators;
    return (fmi3Status)fmu_unsupported(instance, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance,
                                   fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates;
    (void)nContinuousStates;
    return (fmi3Status)fmu_unsupported(instance, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance,
                                             fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals;
    (void)nContinuousStates;
    return (fmi3Status)fmu_unsupported(instance, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance,
                                          size_t *nEventIndicators) {
    (void)nEventIndicators;
    return (fmi3Status)fmu_unsupported(instance, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance,
                                           size_t *nContinuousStates) {
    (void)nContinuousStates;
    return (fmi3Status)fmu_unsupported(instance, "fmi3GetNumberOfContinuousStates");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    fmu_instance *inst = instance;
    if (inst == NULL) return fmi3Error;
    /* without event mode the FMU is in step mode after initialisation */
    if (inst->phase == PHASE_STEP) return fmi3OK;
    return (fmi3Status)fmu_unsupported(instance, "fmi3EnterStepMode outside step mode");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nValueReferences, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    (void)vr;
    (void)nValueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    return (fmi3Status)fmu_unsupported(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)noSetFMUStatePriorToCurrentPoint;
    fmu_instance *inst = instance;
    if (inst == NULL) return fmi3Error;
    int status = fmu_do_step(inst, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = inst->time;
    return (fmi3Status)status;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance,
                                      fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference;
    (void)activationTime;
    return (fmi3Status)fmu_unsupported(instance, "fmi3ActivateModelPartition");
}
