/* What every model behind the FMI wrappers shares (model.h): one logger, the instance state
 * machine's checks, and the serialized FMU state's header around the model's ModelData. */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

const char *model_state_name(int state) {
    switch (state) {
        case STATE_INSTANTIATED: return "Instantiated";
        case STATE_INITIALIZATION: return "InitializationMode";
        case STATE_EVENT: return "EventMode";
        case STATE_CONTINUOUS_TIME: return "ContinuousTimeMode";
        case STATE_STEP: return "StepMode";
        case STATE_TERMINATED: return "Terminated";
        case STATE_ERROR: return "Error";
        default: return "unknown";
    }
}

void model_log(ModelInstance *M, ModelStatus status, const char *fmt, ...) {
    const char *category;
    va_list args;
    if (!M->logger) return;
    if (status < MODEL_WARNING && !M->logging_on) return;
    category = status >= MODEL_ERROR ? "logStatusError" : status == MODEL_WARNING ? "logStatusWarning" : "logEvents";
    va_start(args, fmt);
    vsnprintf(M->message, sizeof(M->message), fmt, args);
    va_end(args);
    M->logger(M, status, category, M->message);
}

ModelStatus model_fail(ModelInstance *M) {
    M->d.state = STATE_ERROR;
    return MODEL_ERROR;
}

ModelStatus model_check_state(ModelInstance *M, int mask, const char *function) {
    if (M->d.state & mask) return MODEL_OK;
    model_log(M, MODEL_ERROR, "%s must not be called in state %s", function, model_state_name(M->d.state));
    return model_fail(M);
}

/* Serialized FMU state: magic, format version, payload size, then the ModelData bytes. */
#define STATE_FORMAT 1u
#define HEADER_SIZE 16u

size_t model_serialized_size(void) { return HEADER_SIZE + sizeof(ModelData); }

void model_serialize(const ModelData *d, unsigned char *buffer) {
    const unsigned int format = STATE_FORMAT, payload = (unsigned int)sizeof(ModelData);
    memset(buffer, 0, HEADER_SIZE);
    memcpy(buffer, MODEL_STATE_MAGIC, 8);
    memcpy(buffer + 8, &format, 4);
    memcpy(buffer + 12, &payload, 4);
    memcpy(buffer + HEADER_SIZE, d, sizeof(ModelData));
}

ModelStatus model_deserialize(ModelInstance *M, const unsigned char *buffer, size_t size, ModelData *d) {
    unsigned int format, payload;
    if (size != model_serialized_size() || memcmp(buffer, MODEL_STATE_MAGIC, 8) != 0) {
        model_log(M, MODEL_ERROR, "serialized FMU state of %u bytes is not a " MODEL_IDENTIFIER " state", (unsigned)size);
        return model_fail(M);
    }
    memcpy(&format, buffer + 8, 4);
    memcpy(&payload, buffer + 12, 4);
    if (format != STATE_FORMAT || payload != sizeof(ModelData)) {
        model_log(M, MODEL_ERROR, "serialized FMU state has format %u and %u bytes, expected format %u and %u bytes",
                  format, payload, STATE_FORMAT, (unsigned)sizeof(ModelData));
        return model_fail(M);
    }
    memcpy(d, buffer + HEADER_SIZE, sizeof(ModelData));
    return model_validate_data(M, d);
}
