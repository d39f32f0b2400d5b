#include "fifo.h"

void fifo_init(fifo_t *q)
{
    q->head = q->tail = q->used = 0;
    q->dropped = 0;
}

static void put(fifo_t *q, uint8_t b)
{
    q->buf[q->head] = b;
    q->head = (q->head + 1) % HYDROCLI_FIFO_BYTES;
    q->used++;
}

static uint8_t get(fifo_t *q)
{
    uint8_t b = q->buf[q->tail];
    q->tail = (q->tail + 1) % HYDROCLI_FIFO_BYTES;
    q->used--;
    return b;
}

static void drop_oldest(fifo_t *q)
{
    (void)get(q);
    uint8_t len = get(q);
    q->tail = (q->tail + len) % HYDROCLI_FIFO_BYTES;
    q->used -= len;
    q->dropped++;
}

void fifo_push(fifo_t *q, uint8_t type, const uint8_t *payload, uint8_t len)
{
    size_t need = (size_t)len + 2;
    if (need > HYDROCLI_FIFO_BYTES)
        return;
    while (HYDROCLI_FIFO_BYTES - q->used < need)
        drop_oldest(q);
    put(q, type);
    put(q, len);
    for (uint8_t i = 0; i < len; i++)
        put(q, payload[i]);
}

int fifo_pop(fifo_t *q, uint8_t *type, uint8_t *payload, uint8_t *len)
{
    if (q->used == 0)
        return 0;
    *type = get(q);
    *len = get(q);
    for (uint8_t i = 0; i < *len; i++)
        payload[i] = get(q);
    return 1;
}

uint32_t fifo_capacity(uint8_t len) { return (uint32_t)(HYDROCLI_FIFO_BYTES / ((size_t)len + 2)); }
