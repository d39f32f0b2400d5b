#include "frame.h"

#include <string.h>

#include "crc16.h"
#include "wire.h"

void frame_bounds(uint8_t type, uint16_t *lo, uint16_t *hi)
{
    uint16_t a = 0, b = FRAME_MAX_PAYLOAD;
    switch (type) {
    case MSG_HELLO: a = 1; b = 1; break;
    case MSG_IDENT: a = 0; b = 17 + 128; break;
    case MSG_CONFIGURE: a = 19; b = 19; break;
    case MSG_START: a = 0; b = 1; break;
    case MSG_STOP: a = 0; b = 0; break;
    case MSG_CONTROLLER: a = 25; b = FRAME_MAX_PAYLOAD; break;
    case MSG_SETPOINTS: a = 4; b = 4 + 4 * 126; break;
    case MSG_HEARTBEAT: a = 0; b = 0; break;
    case MSG_VALVE: a = 8; b = 8; break;
    case MSG_SAMPLE: a = 20; b = 32; break;
    case MSG_DSAMPLE: a = 36; b = 48; break;
    case MSG_FAULT: a = 5; b = 5 + 128; break;
    case MSG_ACK: a = 3; b = 3; break;
    case MSG_NACK: a = 4; b = 4; break;
    default: break;
    }
    *lo = a;
    *hi = b;
}

size_t frame_encode(uint8_t *out, uint8_t version, uint8_t type, uint16_t seq,
                    const uint8_t *payload, uint16_t len)
{
    size_t h = 7;
    out[0] = 0xA5;
    out[1] = version >= 2 ? 0x5B : 0x5A;
    out[2] = type;
    put_u16(out + 3, seq);
    put_u16(out + 5, len);
    if (version >= 2) {
        put_u16(out + 7, crc16(out + 2, 5));
        h = 9;
    }
    if (len)
        memcpy(out + h, payload, len);
    put_u16(out + h + len, crc16(out + 2, h - 2 + len));
    return h + len + 2;
}

void decoder_init(decoder_t *d) { memset(d, 0, sizeof *d); }

size_t decoder_feed(decoder_t *d, const uint8_t *data, size_t n)
{
    size_t room = sizeof d->buf - d->n;
    if (n > room)
        n = room;
    memcpy(d->buf + d->n, data, n);
    d->n += n;
    return n;
}

static void drop(decoder_t *d, size_t k)
{
    memmove(d->buf, d->buf + k, d->n - k);
    d->n -= k;
}

/* Index of the next sync pattern (A5 5A or A5 5B), or of a trailing A5, or n. */
static size_t find_sync(const decoder_t *d)
{
    for (size_t i = 0; i < d->n; i++) {
        if (d->buf[i] != 0xA5)
            continue;
        if (i + 1 == d->n || d->buf[i + 1] == 0x5A || d->buf[i + 1] == 0x5B)
            return i;
    }
    return d->n;
}

int decoder_next(decoder_t *d, frame_t *f)
{
    for (;;) {
        size_t s = find_sync(d);
        d->garbage += (uint32_t)s;
        drop(d, s);
        if (d->n < 2)
            return 0;
        uint8_t version = d->buf[1] == 0x5B ? 2 : 1;
        size_t h = version == 2 ? 9 : 7;
        if (d->n < h)
            return 0;
        uint16_t len = get_u16(d->buf + 5), lo, hi;
        frame_bounds(d->buf[2], &lo, &hi);
        if ((version == 2 && get_u16(d->buf + 7) != crc16(d->buf + 2, 5)) || len < lo ||
            len > hi) {
            d->crc_errors++;
            drop(d, 1);
            continue;
        }
        if (d->n < h + len + 2)
            return 0;
        if (get_u16(d->buf + h + len) != crc16(d->buf + 2, h - 2 + len)) {
            d->crc_errors++;
            drop(d, 1);
            continue;
        }
        uint8_t *held = d->frame;
        size_t total = h + len + 2;
        memcpy(held, d->buf, total);
        drop(d, total);
        f->version = version;
        f->type = held[2];
        f->seq = get_u16(held + 3);
        f->len = len;
        f->payload = held + h;
        return 1;
    }
}
