/* CRC-16/XMODEM (poly 0x1021, init 0x0000, no reflection, no final xor): the checksum of
 * protocol v1 frames, computed over CMD + PAYLOAD. C99, no heap, no OS calls. */
#ifndef GC_CRC16_H
#define GC_CRC16_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Continue a CRC over n more bytes; start with crc = 0. */
uint16_t gc_crc16_update(uint16_t crc, const uint8_t *data, size_t n);
uint16_t gc_crc16(const uint8_t *data, size_t n);

#ifdef __cplusplus
}
#endif
#endif
