/* FMI 2.0 on the generic model core: Model Exchange and Co-Simulation in one
 * binary.  Every fmi2* function is exported (fmpy looks each one up). */
#include <math.h>
#include <string.h>

#include "model.h"

/* The functions keep their standard names; an importer that links several
 * source-code FMUs into one program defines FMI2_FUNCTION_PREFIX to tell
 * them apart (fmi2Functions.h then prefixes every name). */
#include "fmi2Functions.h"

#define INSTANCE(f)                                   \
    Instance *S = (Instance *)c;                      \
    if (!S) return fmi2Error;                         \
    static const char *const fn_name = f;             \
    (void)fn_name

#define M(mode) MODE_BIT(mode)
#define REQUIRE(mask) if (!model_allowed(S, fn_name, (mask))) return fmi2Error

/* The FMI 2 logger is variadic: the message goes in as an argument, never as
 * the format, so a '%' in it is printed as it is. */
static void log_fmi2(Instance *S, int status, const char *category, const char *message) {
    const fmi2CallbackFunctions *f = (const fmi2CallbackFunctions *)S->callbacks;
    if (f && f->logger) f->logger(f->componentEnvironment, S->name, (fmi2Status)status, category, "%s", message);
}


const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    INSTANCE("fmi2SetDebugLogging");
    (void)nCategories; (void)categories;
    S->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; (void)visible;
    Instance probe = {0};  /* logs through the callbacks before an instance exists */
    probe.log = log_fmi2; probe.callbacks = functions; probe.name = (char *)(instanceName ? instanceName : "");
    if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        model_log(&probe, ST_ERROR, "The GUID %s is not this FMU's (%s).", fmuGUID ? fmuGUID : "(null)",
                  INSTANTIATION_TOKEN);
        return NULL;
    }
    Instance *S = model_new(instanceName ? instanceName : "", fmuType == fmi2CoSimulation, loggingOn, log_fmi2);
    if (!S) {
        model_log(&probe, ST_ERROR, "Out of memory for a new instance.");
        return NULL;
    }
    S->callbacks = functions;
    return S;
}

void fmi2FreeInstance(fmi2Component c) { model_free((Instance *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    INSTANCE("fmi2SetupExperiment");
    REQUIRE(M(MODE_INSTANTIATED));
    (void)stopTimeDefined; (void)stopTime;
    if (toleranceDefined && tolerance > 0) S->d.rtol = tolerance;
    S->d.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    INSTANCE("fmi2EnterInitializationMode");
    REQUIRE(M(MODE_INSTANTIATED));
    S->d.mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    INSTANCE("fmi2ExitInitializationMode");
    REQUIRE(M(MODE_INITIALIZATION));
    fmi2Status status = (fmi2Status)model_initialize(S);
    S->d.mode = S->co_simulation ? MODE_STEP : MODE_EVENT;
    return status;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    INSTANCE("fmi2Terminate");
    REQUIRE(M(MODE_EVENT) | M(MODE_CONTINUOUS_TIME) | M(MODE_STEP));
    S->d.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    INSTANCE("fmi2Reset");
    model_reset(S);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    INSTANCE("fmi2GetReal");
    for (size_t i = 0; i < nvr; i++) {
        int status = model_get(S, vr[i], &value[i]);
        if (status != ST_OK) return (fmi2Status)status;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    INSTANCE("fmi2SetReal");
    REQUIRE(BEFORE_INIT | RUNNING);
    for (size_t i = 0; i < nvr; i++) {
        int status = model_set(S, vr[i], value[i]);
        if (status != ST_OK) return (fmi2Status)status;
    }
    return fmi2OK;
}

/* Every variable is a Real. */
#define OTHER_TYPE(Name, T)                                                                              \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]) {    \
        (void)vr; (void)value;                                                                           \
        return nvr == 0 ? fmi2OK : (fmi2Status)model_unsupported(c, "variables of type " #Name);                           \
    }                                                                                                    \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const T value[]) { \
        (void)vr; (void)value;                                                                           \
        return nvr == 0 ? fmi2OK : (fmi2Status)model_unsupported(c, "variables of type " #Name);                           \
    }
OTHER_TYPE(Integer, fmi2Integer)
OTHER_TYPE(Boolean, fmi2Boolean)
OTHER_TYPE(String, fmi2String)

/* -- FMU state ------------------------------------------------------------------ */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    INSTANCE("fmi2GetFMUstate");
    return (fmi2Status)model_get_state(S, FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    INSTANCE("fmi2SetFMUstate");
    return (fmi2Status)model_set_state(S, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    if (FMUstate) model_free_state(FMUstate);
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c; (void)FMUstate;
    *size = model_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    INSTANCE("fmi2SerializeFMUstate");
    return (fmi2Status)model_serialize(S, FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    INSTANCE("fmi2DeSerializeFMUstate");
    return (fmi2Status)model_deserialize(S, (const unsigned char *)serializedState, size, FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return (fmi2Status)model_unsupported(c, "directional derivatives");
}

/* -- Model Exchange ---------------------------------------------------------------- */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    INSTANCE("fmi2EnterEventMode");
    REQUIRE(M(MODE_CONTINUOUS_TIME) | M(MODE_EVENT));
    S->d.mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    INSTANCE("fmi2NewDiscreteStates");
    REQUIRE(M(MODE_EVENT));
    memset(eventInfo, 0, sizeof *eventInfo);
    int switched, status = model_events(S, &switched);  /* the automata's switches, chained inside */
    double next = model_next_event(S);
    eventInfo->nextEventTimeDefined = next != INFINITY;
    eventInfo->nextEventTime = eventInfo->nextEventTimeDefined ? next : 0;
    return (fmi2Status)status;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    INSTANCE("fmi2EnterContinuousTimeMode");
    REQUIRE(M(MODE_EVENT));
    S->d.mode = MODE_CONTINUOUS_TIME;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    INSTANCE("fmi2CompletedIntegratorStep");
    REQUIRE(M(MODE_CONTINUOUS_TIME));
    (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return (fmi2Status)model_completed_step(S);
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    INSTANCE("fmi2SetTime");
    REQUIRE(M(MODE_EVENT) | M(MODE_CONTINUOUS_TIME));
    S->d.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    INSTANCE("fmi2SetContinuousStates");
    REQUIRE(M(MODE_CONTINUOUS_TIME));
    return (fmi2Status)model_put_states(S, x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    INSTANCE("fmi2GetDerivatives");
    REQUIRE(RUNNING | M(MODE_TERMINATED));
    return (fmi2Status)model_derivatives(S, derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    INSTANCE("fmi2GetEventIndicators");
    REQUIRE(RUNNING | M(MODE_TERMINATED));
    return (fmi2Status)model_indicators(S, eventIndicators, ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    INSTANCE("fmi2GetContinuousStates");
    return (fmi2Status)model_states(S, x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    INSTANCE("fmi2GetNominalsOfContinuousStates");
    return (fmi2Status)model_nominals(S, x_nominal, nx);
}

/* -- Co-Simulation -------------------------------------------------------------------- */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    return nvr == 0 ? fmi2OK : (fmi2Status)model_unsupported(c, "input interpolation (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    return nvr == 0 ? fmi2OK : (fmi2Status)model_unsupported(c, "output derivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    INSTANCE("fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)model_do_step(S, fn_name, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) { return (fmi2Status)model_unsupported(c, "asynchronous steps to cancel"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return (fmi2Status)model_unsupported(c, "asynchronous status");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    INSTANCE("fmi2GetRealStatus");
    if (s != fmi2LastSuccessfulTime) return (fmi2Status)model_unsupported(c, "such status");
    *value = S->d.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return (fmi2Status)model_unsupported(c, "integer status");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return (fmi2Status)model_unsupported(c, "boolean status");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return (fmi2Status)model_unsupported(c, "string status");
}
