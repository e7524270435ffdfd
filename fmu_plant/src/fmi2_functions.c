/* FMI 2.0 interface onto model.h: a thin translation that knows no model (the HovercraftPlant
 * and the controller FMU are both built from it). Model exchange and co-simulation; memory comes
 * from the importer's allocateMemory. */
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

typedef struct {
    ModelInstance model;
    fmi2CallbackFunctions callbacks;
} Fmi2Instance;

static void fmi2_logger(ModelInstance *M, ModelStatus status, const char *category, const char *message) {
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *)M->callbacks;
    /* FMI 2 loggers take a format string: pass the finished message through "%s". */
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, M->name, (fmi2Status)status, category, "%s", message);
}

#define MODEL(c) (&((Fmi2Instance *)(c))->model)
#define BEGIN(function, mask)                                                  \
    ModelInstance *M = MODEL(c);                                               \
    if (!c) return fmi2Error;                                                  \
    if (model_check_state(M, (mask), #function) != MODEL_OK) return fmi2Error;

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    if (!c) return fmi2Error;
    MODEL(c)->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Fmi2Instance *I;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                              "%s", "GUID does not match " INSTANTIATION_TOKEN ": the model description and the binary differ");
        return NULL;
    }
    I = (Fmi2Instance *)functions->allocateMemory(1, sizeof(Fmi2Instance));
    if (!I) return NULL;
    memset(I, 0, sizeof(*I));
    I->callbacks = *functions;
    I->model.callbacks = &I->callbacks;
    I->model.environment = functions->componentEnvironment;
    I->model.logger = fmi2_logger;
    I->model.logging_on = loggingOn;
    I->model.type = fmuType == fmi2CoSimulation ? INTERFACE_CO_SIMULATION : INTERFACE_MODEL_EXCHANGE;
    strncpy(I->model.name, instanceName ? instanceName : MODEL_IDENTIFIER, sizeof(I->model.name) - 1);
    model_reset(&I->model);
    return I;
}

void fmi2FreeInstance(fmi2Component c) {
    Fmi2Instance *I = (Fmi2Instance *)c;
    if (I) I->callbacks.freeMemory(I);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    BEGIN(fmi2SetupExperiment, STATE_INSTANTIATED)
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    return (fmi2Status)model_set_time(M, startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    BEGIN(fmi2EnterInitializationMode, STATE_INSTANTIATED)
    M->d.state = STATE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    BEGIN(fmi2ExitInitializationMode, STATE_INITIALIZATION)
    return (fmi2Status)model_exit_initialization(M);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    BEGIN(fmi2Terminate, STATE_RUNNING)
    M->d.state = STATE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    BEGIN(fmi2Reset, STATE_ANY)
    model_reset(M);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    size_t i;
    BEGIN(fmi2GetReal, STATE_INSPECTABLE)
    for (i = 0; i < nvr; i++)
        if (model_get_real(M, vr[i], &value[i]) != MODEL_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    size_t i;
    BEGIN(fmi2SetReal, STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_RUNNING)
    for (i = 0; i < nvr; i++)
        if (model_set_real(M, vr[i], value[i]) != MODEL_OK) return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    size_t i;
    int v;
    BEGIN(fmi2GetBoolean, STATE_INSPECTABLE)
    for (i = 0; i < nvr; i++) {
        if (model_get_boolean(M, vr[i], &v) != MODEL_OK) return fmi2Error;
        value[i] = v ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    size_t i;
    BEGIN(fmi2SetBoolean, STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_RUNNING)
    for (i = 0; i < nvr; i++)
        if (model_set_boolean(M, vr[i], value[i]) != MODEL_OK) return fmi2Error;
    return fmi2OK;
}

static fmi2Status no_variables_of_type(fmi2Component c, size_t nvr, const char *function) {
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    model_log(MODEL(c), MODEL_ERROR, "%s: the model has no variables of this type", function);
    return (fmi2Status)model_fail(MODEL(c));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return no_variables_of_type(c, nvr, "fmi2GetInteger");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return no_variables_of_type(c, nvr, "fmi2SetInteger");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    (void)vr;
    (void)value;
    return no_variables_of_type(c, nvr, "fmi2GetString");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    (void)vr;
    (void)value;
    return no_variables_of_type(c, nvr, "fmi2SetString");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ModelData *copy;
    BEGIN(fmi2GetFMUstate, STATE_ANY)
    copy = *FMUstate ? (ModelData *)*FMUstate
                     : (ModelData *)((Fmi2Instance *)c)->callbacks.allocateMemory(1, sizeof(ModelData));
    if (!copy) return (fmi2Status)model_fail(M);
    *copy = M->d;
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    BEGIN(fmi2SetFMUstate, STATE_ANY)
    if (!FMUstate) {
        model_log(M, MODEL_ERROR, "fmi2SetFMUstate: the FMU state is NULL");
        return (fmi2Status)model_fail(M);
    }
    M->d = *(const ModelData *)FMUstate;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    if (!c) return fmi2Error;
    if (FMUstate && *FMUstate) {
        ((Fmi2Instance *)c)->callbacks.freeMemory(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c;
    (void)FMUstate;
    *size = model_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    BEGIN(fmi2SerializeFMUstate, STATE_ANY)
    if (!FMUstate || size != model_serialized_size()) {
        model_log(M, MODEL_ERROR, "fmi2SerializeFMUstate needs a buffer of %u bytes", (unsigned)model_serialized_size());
        return (fmi2Status)model_fail(M);
    }
    model_serialize((const ModelData *)FMUstate, (unsigned char *)serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    ModelData data;
    ModelData *copy;
    BEGIN(fmi2DeSerializeFMUstate, STATE_ANY)
    if (model_deserialize(M, (const unsigned char *)serializedState, size, &data) != MODEL_OK) return fmi2Error;
    copy = *FMUstate ? (ModelData *)*FMUstate
                     : (ModelData *)((Fmi2Instance *)c)->callbacks.allocateMemory(1, sizeof(ModelData));
    if (!copy) return (fmi2Status)model_fail(M);
    *copy = data;
    *FMUstate = copy;
    return fmi2OK;
}

static fmi2Status unsupported(fmi2Component c, const char *function) {
    if (!c) return fmi2Error;
    model_log(MODEL(c), MODEL_ERROR, "%s is not supported by this FMU", function);
    return (fmi2Status)model_fail(MODEL(c));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

/* Model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    BEGIN(fmi2EnterEventMode, STATE_EVENT | STATE_CONTINUOUS_TIME)
    M->d.state = STATE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo) {
    BEGIN(fmi2NewDiscreteStates, STATE_EVENT)
    /* The discrete states are the friction modes of u, v and r. */
    eventInfo->valuesOfContinuousStatesChanged = model_event_update(M) ? fmi2True : fmi2False;
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = fmi2False;
    eventInfo->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    BEGIN(fmi2EnterContinuousTimeMode, STATE_EVENT)
    M->d.state = STATE_CONTINUOUS_TIME;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    BEGIN(fmi2CompletedIntegratorStep, STATE_CONTINUOUS_TIME)
    (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    BEGIN(fmi2SetTime, STATE_EVENT | STATE_CONTINUOUS_TIME)
    return (fmi2Status)model_set_time(M, time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    BEGIN(fmi2SetContinuousStates, STATE_CONTINUOUS_TIME | STATE_EVENT)
    return (fmi2Status)model_set_states(M, x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    BEGIN(fmi2GetDerivatives, STATE_INSPECTABLE)
    return (fmi2Status)model_get_derivatives(M, derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    BEGIN(fmi2GetEventIndicators, STATE_INSPECTABLE)
    return (fmi2Status)model_get_event_indicators(M, eventIndicators, ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    BEGIN(fmi2GetContinuousStates, STATE_INSPECTABLE)
    return (fmi2Status)model_get_states(M, x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    BEGIN(fmi2GetNominalsOfContinuousStates, STATE_INSPECTABLE)
    return (fmi2Status)model_get_nominals(M, x_nominal, nx);
}

/* Co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    BEGIN(fmi2DoStep, STATE_STEP)
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)model_do_step(M, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    BEGIN(fmi2GetRealStatus, STATE_INSPECTABLE)
    if (s != fmi2LastSuccessfulTime) return unsupported(c, "fmi2GetRealStatus for this status kind");
    *value = model_time(M);
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
