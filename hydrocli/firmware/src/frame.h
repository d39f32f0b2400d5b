/* Frames of the hydrocli DAQ protocol (docs/daq-protocol.md section 2): encoder and the
 * resynchronising decoder.  No allocation: the decoder keeps its bytes in a fixed buffer. */
#ifndef HYDROCLI_FRAME_H
#define HYDROCLI_FRAME_H

#include <stddef.h>
#include <stdint.h>

#define FRAME_MAX_PAYLOAD 512
#define FRAME_OVERHEAD_V1 9
#define FRAME_OVERHEAD_V2 11
#define FRAME_MAX (FRAME_MAX_PAYLOAD + FRAME_OVERHEAD_V2)

enum msg_type {
    MSG_HELLO = 0x01,
    MSG_IDENT = 0x02,
    MSG_CONFIGURE = 0x10,
    MSG_START = 0x11,
    MSG_STOP = 0x12,
    MSG_CONTROLLER = 0x13,
    MSG_SETPOINTS = 0x14,
    MSG_HEARTBEAT = 0x15,
    MSG_VALVE = 0x20,
    MSG_SAMPLE = 0x30,
    MSG_DSAMPLE = 0x31,
    MSG_FAULT = 0x40,
    MSG_ACK = 0x7E,
    MSG_NACK = 0x7F
};

typedef struct {
    uint8_t type;
    uint16_t seq;
    uint16_t len;
    uint8_t version; /* 1 or 2: the frame's own version */
    const uint8_t *payload;
} frame_t;

typedef struct {
    uint8_t buf[2 * FRAME_MAX];
    uint8_t frame[FRAME_MAX]; /* the frame decoder_next handed out */
    size_t n;
    uint32_t crc_errors;
    uint32_t garbage;
} decoder_t;

/* Encode a frame of `version` into out (at least len + FRAME_OVERHEAD_V2 bytes); returns
 * its size. */
size_t frame_encode(uint8_t *out, uint8_t version, uint8_t type, uint16_t seq,
                    const uint8_t *payload, uint16_t len);

/* Payload length bounds of a message type (unknown types: 0 .. 512). */
void frame_bounds(uint8_t type, uint16_t *lo, uint16_t *hi);

void decoder_init(decoder_t *d);

/* Append bytes (as many as fit; returns how many were taken). */
size_t decoder_feed(decoder_t *d, const uint8_t *data, size_t n);

/* Next complete frame, or 0 if none yet; f->payload points into the decoder and stays
 * valid until the next call. */
int decoder_next(decoder_t *d, frame_t *f);

#endif
