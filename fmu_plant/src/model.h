/* The model interface behind the FMI wrappers fmi2_functions.c and fmi3_functions.c: status
 * codes, instance states, the instance and the model functions they call. Each FMU built from
 * these wrappers brings its own config.h (identity), model_data.h (its ModelData: plain numbers
 * with an instance state, NUM_STATES, NUM_EVENT_INDICATORS) and a model.c implementing the
 * functions below; the HovercraftPlant's are in this folder (eq. (3)), the controller FMU's in
 * controller_runtime/native/fmu/. The wrappers know nothing of either model. */
#ifndef ACV_MODEL_H
#define ACV_MODEL_H

#include <stddef.h>

#include "config.h"

/* Same numbers as fmi2Status and fmi3Status. */
typedef enum { MODEL_OK = 0, MODEL_WARNING = 1, MODEL_DISCARD = 2, MODEL_ERROR = 3, MODEL_FATAL = 4 } ModelStatus;

typedef enum { INTERFACE_MODEL_EXCHANGE = 0, INTERFACE_CO_SIMULATION = 1 } InterfaceType;

/* Instance states; each FMI function lists the states it may be called in as a mask. */
typedef enum {
    STATE_INSTANTIATED = 1 << 0,
    STATE_INITIALIZATION = 1 << 1,
    STATE_EVENT = 1 << 2,
    STATE_CONTINUOUS_TIME = 1 << 3,
    STATE_STEP = 1 << 4,
    STATE_TERMINATED = 1 << 5,
    STATE_ERROR = 1 << 6
} ModelState;

#include "model_data.h" /* after ModelState: a model's ModelData holds one */

#define STATE_ANY 0x7F
#define STATE_RUNNING (STATE_EVENT | STATE_CONTINUOUS_TIME | STATE_STEP)
#define STATE_INSPECTABLE (STATE_INITIALIZATION | STATE_RUNNING | STATE_TERMINATED | STATE_ERROR)

struct ModelInstance;
typedef void (*ModelLogger)(struct ModelInstance *instance, ModelStatus status, const char *category,
                            const char *message);

typedef struct ModelInstance {
    ModelData d;
    InterfaceType type;
    int logging_on;
    char name[128];
    ModelLogger logger;        /* set by the wrapper; forwards to the importer's callback */
    const void *callbacks;     /* the wrapper's own data (FMI 2 callback struct) */
    void *environment;         /* the importer's instance environment */
    char message[512];
} ModelInstance;

/* Set every variable to its start value and the instance to STATE_INSTANTIATED. */
void model_reset(ModelInstance *M);

/* The name of a ModelState, for messages. */
const char *model_state_name(int state);

/* Logs through the wrapper's logger; errors and warnings always, the rest when logging is on. */
void model_log(ModelInstance *M, ModelStatus status, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

/* MODEL_OK if the instance is in one of the states of mask, else logs and enters STATE_ERROR. */
ModelStatus model_check_state(ModelInstance *M, int mask, const char *function);

/* Enters STATE_ERROR and returns MODEL_ERROR: every failing call ends through here. */
ModelStatus model_fail(ModelInstance *M);

ModelStatus model_get_real(ModelInstance *M, unsigned int vr, double *value);
ModelStatus model_set_real(ModelInstance *M, unsigned int vr, double value);
ModelStatus model_get_boolean(ModelInstance *M, unsigned int vr, int *value);
ModelStatus model_set_boolean(ModelInstance *M, unsigned int vr, int value);

/* Checks the parameters together and leaves initialization (FMI exitInitializationMode). */
ModelStatus model_exit_initialization(ModelInstance *M);

/* Co-simulation: advance from t by dt with fixed RK4 steps of at most h_internal. */
ModelStatus model_do_step(ModelInstance *M, double t, double dt);

/* Model exchange. */
ModelStatus model_set_time(ModelInstance *M, double t);
/* The instance's time: the end of the last step, or the start time. */
double model_time(const ModelInstance *M);
ModelStatus model_set_states(ModelInstance *M, const double *x, size_t n);
ModelStatus model_get_states(ModelInstance *M, double *x, size_t n);
ModelStatus model_get_derivatives(ModelInstance *M, double *dx, size_t n);
ModelStatus model_get_event_indicators(ModelInstance *M, double *z, size_t n);
ModelStatus model_get_nominals(ModelInstance *M, double *nominals, size_t n);

/* Model exchange event mode: re-derive the friction modes whose indicator reached zero (a moving
 * u, v or r that reached 0 is set to exactly 0). Returns whether a state value was changed. */
int model_event_update(ModelInstance *M);

/* A ModelData read from outside (deserialization) checked before it is set: MODEL_OK, or logged. */
ModelStatus model_validate_data(ModelInstance *M, const ModelData *d);

/* FMU state serialization (model_common.c): a fixed header (MODEL_STATE_MAGIC of model_data.h)
 * followed by the ModelData bytes. */
size_t model_serialized_size(void);
void model_serialize(const ModelData *d, unsigned char *buffer);
ModelStatus model_deserialize(ModelInstance *M, const unsigned char *buffer, size_t size, ModelData *d);

#endif
