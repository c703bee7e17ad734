/* FMI 3.0 on the generic model core: Model Exchange and Co-Simulation in one
 * binary.  Every fmi3* function is exported (fmpy looks each one up); those
 * that do not apply to a mechanism (clocks, other types, scheduled execution)
 * return fmi3Error with a message. */
#include <math.h>
#include <string.h>

#include "model.h"

/* The functions keep their standard names; an importer that links several
 * source-code FMUs into one program defines FMI3_FUNCTION_PREFIX to tell
 * them apart (fmi3Functions.h then prefixes every name). */
#include "fmi3Functions.h"

#define INSTANCE(f)                                                 \
    Instance *S = (Instance *)instance;                             \
    if (!S) return fmi3Error;                                       \
    static const char *const fn_name = f;                           \
    (void)fn_name

#define M(mode) MODE_BIT(mode)
#define REQUIRE(mask) if (!model_allowed(S, fn_name, (mask))) return fmi3Error

static void log_fmi3(Instance *S, int status, const char *category, const char *message) {
    fmi3LogMessageCallback cb = (fmi3LogMessageCallback)S->log_message;
    if (cb) cb(S->environment, (fmi3Status)status, category, message);
}


const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    INSTANCE("fmi3SetDebugLogging");
    (void)nCategories; (void)categories;
    S->logging_on = loggingOn;
    return fmi3OK;
}

static Instance *instantiate(fmi3String name, fmi3String token, int cs, fmi3Boolean loggingOn,
                             fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage) {
    Instance probe = {0};  /* logs through the callback before an instance exists */
    probe.log = log_fmi3; probe.environment = env; probe.log_message = (void (*)(void))logMessage;
    if (!token || strcmp(token, INSTANTIATION_TOKEN) != 0) {
        model_log(&probe, ST_ERROR, "The instantiation token %s is not this FMU's (%s).", token ? token : "(null)",
                  INSTANTIATION_TOKEN);
        return NULL;
    }
    Instance *S = model_new(name ? name : "", cs, loggingOn, log_fmi3);
    if (!S) {
        model_log(&probe, ST_ERROR, "Out of memory for a new instance.");
        return NULL;
    }
    S->environment = env;
    S->log_message = (void (*)(void))logMessage;
    return S;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    return instantiate(instanceName, instantiationToken, 0, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    Instance *S = instantiate(instanceName, instantiationToken, 1, loggingOn, instanceEnvironment, logMessage);
    if (S && eventModeUsed) {
        model_log(S, ST_ERROR, "This FMU has no event mode in Co-Simulation (hasEventMode is false).");
        model_free(S);
        return NULL;
    }
    return S;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    Instance probe = {0};
    probe.log = log_fmi3; probe.environment = instanceEnvironment; probe.log_message = (void (*)(void))logMessage;
    model_log(&probe, ST_ERROR, "This FMU has no Scheduled Execution interface.");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { model_free((Instance *)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    INSTANCE("fmi3EnterInitializationMode");
    REQUIRE(M(MODE_INSTANTIATED));
    (void)stopTimeDefined; (void)stopTime;
    if (toleranceDefined && tolerance > 0) S->d.rtol = tolerance;
    S->d.time = startTime;
    S->d.mode = MODE_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    INSTANCE("fmi3ExitInitializationMode");
    REQUIRE(M(MODE_INITIALIZATION));
    fmi3Status status = (fmi3Status)model_initialize(S);
    S->d.mode = S->co_simulation ? MODE_STEP : MODE_EVENT;
    return status;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    INSTANCE("fmi3EnterEventMode");
    if (S->co_simulation) return (fmi3Status)model_unsupported(instance, "event mode in Co-Simulation");
    REQUIRE(M(MODE_CONTINUOUS_TIME) | M(MODE_EVENT));
    S->d.mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    INSTANCE("fmi3Terminate");
    REQUIRE(M(MODE_EVENT) | M(MODE_CONTINUOUS_TIME) | M(MODE_STEP));
    S->d.mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    INSTANCE("fmi3Reset");
    model_reset(S);
    return fmi3OK;
}

/* -- values ------------------------------------------------------------------ */

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    INSTANCE("fmi3GetFloat64");
    if (nValues != nValueReferences) {
        model_log(S, ST_ERROR, "fmi3GetFloat64: every variable is a scalar, so nValues must be %zu, got %zu.",
                  nValueReferences, nValues);
        return fmi3Error;
    }
    for (size_t i = 0; i < nValueReferences; i++) {
        int status = model_get(S, valueReferences[i], &values[i]);
        if (status != ST_OK) return (fmi3Status)status;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    INSTANCE("fmi3SetFloat64");
    REQUIRE(BEFORE_INIT | RUNNING);
    if (nValues != nValueReferences) {
        model_log(S, ST_ERROR, "fmi3SetFloat64: every variable is a scalar, so nValues must be %zu, got %zu.",
                  nValueReferences, nValues);
        return fmi3Error;
    }
    for (size_t i = 0; i < nValueReferences; i++) {
        int status = model_set(S, valueReferences[i], values[i]);
        if (status != ST_OK) return (fmi3Status)status;
    }
    return fmi3OK;
}

/* -- FMU state ---------------------------------------------------------------- */

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    INSTANCE("fmi3GetFMUState");
    return (fmi3Status)model_get_state(S, FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    INSTANCE("fmi3SetFMUState");
    return (fmi3Status)model_set_state(S, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)instance;
    if (FMUState) model_free_state(FMUState);
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)instance; (void)FMUState;
    *size = model_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    INSTANCE("fmi3SerializeFMUState");
    return (fmi3Status)model_serialize(S, FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    INSTANCE("fmi3DeserializeFMUState");
    return (fmi3Status)model_deserialize(S, serializedState, size, FMUState);
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    INSTANCE("fmi3EvaluateDiscreteStates");
    (void)S;
    return fmi3OK;  /* there are none */
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    INSTANCE("fmi3UpdateDiscreteStates");
    REQUIRE(M(MODE_EVENT) | M(MODE_STEP));
    *discreteStatesNeedUpdate = fmi3False;  /* the automata's switches are chained inside */
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    int switched, status = S->co_simulation ? ST_OK : model_events(S, &switched);
    double next = model_next_event(S);
    *nextEventTimeDefined = !S->co_simulation && next != INFINITY;
    *nextEventTime = *nextEventTimeDefined ? next : 0;
    return (fmi3Status)status;
}

/* -- Model Exchange -------------------------------------------------------------- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    INSTANCE("fmi3EnterContinuousTimeMode");
    REQUIRE(M(MODE_EVENT));
    S->d.mode = MODE_CONTINUOUS_TIME;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    INSTANCE("fmi3CompletedIntegratorStep");
    REQUIRE(M(MODE_CONTINUOUS_TIME));
    (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return (fmi3Status)model_completed_step(S);
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    INSTANCE("fmi3SetTime");
    REQUIRE(M(MODE_EVENT) | M(MODE_CONTINUOUS_TIME));
    S->d.time = time;  /* autonomous: nothing depends on time itself */
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    INSTANCE("fmi3SetContinuousStates");
    REQUIRE(M(MODE_CONTINUOUS_TIME));
    return (fmi3Status)model_put_states(S, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    INSTANCE("fmi3GetContinuousStateDerivatives");
    REQUIRE(RUNNING | M(MODE_TERMINATED));
    return (fmi3Status)model_derivatives(S, derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    INSTANCE("fmi3GetEventIndicators");
    REQUIRE(RUNNING | M(MODE_TERMINATED));
    return (fmi3Status)model_indicators(S, eventIndicators, nEventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    INSTANCE("fmi3GetContinuousStates");
    return (fmi3Status)model_states(S, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
    INSTANCE("fmi3GetNominalsOfContinuousStates");
    return (fmi3Status)model_nominals(S, nominals, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    INSTANCE("fmi3GetNumberOfEventIndicators");
    *nEventIndicators = NI;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    INSTANCE("fmi3GetNumberOfContinuousStates");
    *nContinuousStates = NX;
    return fmi3OK;
}

/* -- Co-Simulation ------------------------------------------------------------------ */

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    INSTANCE("fmi3EnterStepMode");
    REQUIRE(M(MODE_INITIALIZATION) | M(MODE_EVENT) | M(MODE_STEP));
    S->d.mode = MODE_STEP;
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    INSTANCE("fmi3DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    fmi3Status status = (fmi3Status)model_do_step(S, fn_name, currentCommunicationPoint, communicationStepSize);
    *lastSuccessfulTime = S->d.time;
    return status;
}
