#include "gc_crc16.h"

/* Bitwise on purpose: 64-byte frames at 1 kHz do not need a 512-byte table in flash. */
uint16_t gc_crc16_update(uint16_t crc, const uint8_t *data, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    crc ^= (uint16_t)((uint16_t)data[i] << 8);
    for (int b = 0; b < 8; ++b) {
      crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
  }
  return crc;
}

uint16_t gc_crc16(const uint8_t *data, size_t n) { return gc_crc16_update(0, data, n); }
