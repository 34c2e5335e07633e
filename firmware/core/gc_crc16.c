#include "gc_crc16.h"

/* Bitwise on purpose: 64-byte frames at 1 kHz do not need a 512-byte table in flash. */
uint16_t gc_crc16_update(uint16_t crc, const uint8_t *data, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    crc ^= (uint16_t)((uint16_t)data[i] << 8);
    for (int b = 0; b < 8; ++b) {
      uint16_t shifted = (uint16_t)((unsigned)crc << 1u);
      crc = (crc & 0x8000u) ? (uint16_t)(shifted ^ 0x1021u) : shifted;
    }
  }
  return crc;
}

uint16_t gc_crc16(const uint8_t *data, size_t n) { return gc_crc16_update(0, data, n); }
