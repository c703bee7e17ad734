/* FMU states for both FMI versions: a copy of ModelData, and its bytes behind
 * a header naming the model (see model.h). */
#include "model.h"

#include <stdlib.h>
#include <string.h>

typedef struct {
    char tag[8];                          /* "ECFMU1\0" */
    char token[sizeof INSTANTIATION_TOKEN];
    size_t size;                          /* sizeof(ModelData) as compiled */
} StateHeader;

int model_get_state(Instance *S, void **state) {
    if (!*state) *state = malloc(sizeof(ModelData));
    if (!*state) {
        model_log(S, ST_ERROR, "Out of memory for an FMU state.");
        return ST_ERROR;
    }
    memcpy(*state, &S->d, sizeof(ModelData));
    return ST_OK;
}

int model_set_state(Instance *S, const void *state) {
    if (!state) {
        model_log(S, ST_ERROR, "The FMU state to set is null.");
        return ST_ERROR;
    }
    Mode mode = S->d.mode;  /* the instance stays where it is in the state machine */
    memcpy(&S->d, state, sizeof(ModelData));
    S->d.mode = mode;
    return ST_OK;
}

void model_free_state(void **state) {
    free(*state);
    *state = NULL;
}

size_t model_serialized_size(void) {
    return sizeof(StateHeader) + sizeof(ModelData);
}

static void header_of(StateHeader *h) {
    memset(h, 0, sizeof *h);
    memcpy(h->tag, "ECFMU1", 7);
    memcpy(h->token, INSTANTIATION_TOKEN, sizeof INSTANTIATION_TOKEN);
    h->size = sizeof(ModelData);
}

int model_serialize(Instance *S, const void *state, unsigned char *bytes, size_t size) {
    if (!state || size != model_serialized_size()) {
        model_log(S, ST_ERROR, "Serializing an FMU state needs the state and %zu bytes, got %zu.",
                  model_serialized_size(), size);
        return ST_ERROR;
    }
    StateHeader h;
    header_of(&h);
    memcpy(bytes, &h, sizeof h);
    memcpy(bytes + sizeof h, state, sizeof(ModelData));
    return ST_OK;
}

int model_deserialize(Instance *S, const unsigned char *bytes, size_t size, void **state) {
    StateHeader h, mine;
    header_of(&mine);
    if (size != model_serialized_size() || (memcpy(&h, bytes, sizeof h), memcmp(&h, &mine, sizeof h) != 0)) {
        model_log(S, ST_ERROR, "These %zu bytes are not a serialized state of this FMU.", size);
        return ST_ERROR;
    }
    if (!*state) *state = malloc(sizeof(ModelData));  /* fmpy passes a null state: the FMU allocates it */
    if (!*state) {
        model_log(S, ST_ERROR, "Out of memory for an FMU state.");
        return ST_ERROR;
    }
    memcpy(*state, bytes + sizeof h, sizeof(ModelData));
    return ST_OK;
}

