/* The device's send FIFO: whole messages (type, payload) in a byte ring, framed only when
 * they are sent.  When it is full the oldest whole messages are dropped (never part of
 * one), so the host sees lost samples and nothing torn. */
#ifndef HYDROCLI_FIFO_H
#define HYDROCLI_FIFO_H

#include <stddef.h>
#include <stdint.h>

#include "hydrocli_config.h"

typedef struct {
    uint8_t buf[HYDROCLI_FIFO_BYTES];
    size_t head, tail, used; /* bytes */
    uint32_t dropped;        /* messages dropped to make room since START */
} fifo_t;

void fifo_init(fifo_t *q);

/* Queue one message (payload up to 255 B), dropping the oldest ones if it does not fit. */
void fifo_push(fifo_t *q, uint8_t type, const uint8_t *payload, uint8_t len);

/* Take the oldest message out; returns 0 if the FIFO is empty. */
int fifo_pop(fifo_t *q, uint8_t *type, uint8_t *payload, uint8_t *len);

/* Messages of a `len`-byte payload the FIFO holds when it has nothing else. */
uint32_t fifo_capacity(uint8_t len);

#endif
