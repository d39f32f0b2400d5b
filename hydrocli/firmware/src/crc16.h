/* CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR). */
#ifndef HYDROCLI_CRC16_H
#define HYDROCLI_CRC16_H

#include <stddef.h>
#include <stdint.h>

uint16_t crc16(const uint8_t *p, size_t n);
uint16_t crc16_update(uint16_t crc, const uint8_t *p, size_t n);

#endif
