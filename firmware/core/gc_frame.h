/* Protocol v1 framing: 0xAA | LEN | CMD | PAYLOAD | CRC_HI | CRC_LO | 0xBB.
 * LEN counts CMD + PAYLOAD (1..64); the CRC (gc_crc16.h) covers CMD + PAYLOAD.
 *
 * The parser keeps the bytes of the frame it is assembling in a fixed buffer. When a candidate
 * frame is rejected (bad LEN, bad tail, bad CRC) it drops only the candidate's head byte and scans
 * the buffered bytes again, so a real frame hidden behind garbage or a truncated frame is still
 * found. It never blocks and accepts frames split across any number of feeds. */
#ifndef GC_FRAME_H
#define GC_FRAME_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define GC_FRAME_HEAD 0xAAu
#define GC_FRAME_TAIL 0xBBu
#define GC_FRAME_MAX_LEN 64u                       /* CMD + PAYLOAD */
#define GC_FRAME_MAX_PAYLOAD (GC_FRAME_MAX_LEN - 1u) /* 63 */
#define GC_FRAME_OVERHEAD 5u                       /* head, len, crc x2, tail */
#define GC_FRAME_MAX_BYTES (GC_FRAME_MAX_LEN + GC_FRAME_OVERHEAD) /* 69 */

typedef struct {
  uint8_t cmd;
  uint8_t payload_len;
  uint8_t payload[GC_FRAME_MAX_PAYLOAD];
} gc_frame_t;

typedef struct {
  uint8_t buf[GC_FRAME_MAX_BYTES];
  uint8_t n;
  uint32_t frames_ok;      /* frames delivered */
  uint32_t crc_errors;     /* candidates with a good tail and a bad CRC */
  uint32_t frame_errors;   /* candidates with LEN outside 1..64 or a bad tail byte */
  uint32_t garbage_bytes;  /* bytes skipped while looking for a head byte */
} gc_parser_t;

typedef void (*gc_frame_cb)(void *ctx, const gc_frame_t *frame);

void gc_parser_init(gc_parser_t *p);
/* Feed n bytes; calls on_frame for every complete valid frame, in order. Returns frames found. */
size_t gc_parser_feed(gc_parser_t *p, const uint8_t *data, size_t n, gc_frame_cb on_frame,
                      void *ctx);

/* Build a frame into out (capacity cap). Returns the frame size, or 0 when payload_len > 63 or
 * the frame does not fit in cap. */
size_t gc_frame_build(uint8_t cmd, const uint8_t *payload, size_t payload_len, uint8_t *out,
                      size_t cap);

/* Big-endian field helpers shared by the command handler and the tests. */
static inline void gc_put_u16(uint8_t *p, uint16_t v) {
  p[0] = (uint8_t)(v >> 8);
  p[1] = (uint8_t)v;
}
static inline void gc_put_u32(uint8_t *p, uint32_t v) {
  p[0] = (uint8_t)(v >> 24);
  p[1] = (uint8_t)(v >> 16);
  p[2] = (uint8_t)(v >> 8);
  p[3] = (uint8_t)v;
}
static inline uint16_t gc_get_u16(const uint8_t *p) {
  return (uint16_t)(((uint16_t)p[0] << 8) | p[1]);
}
static inline uint32_t gc_get_u32(const uint8_t *p) {
  return ((uint32_t)p[0] << 24) | ((uint32_t)p[1] << 16) | ((uint32_t)p[2] << 8) | p[3];
}
static inline int16_t gc_get_i16(const uint8_t *p) { return (int16_t)gc_get_u16(p); }
static inline void gc_put_i16(uint8_t *p, int16_t v) { gc_put_u16(p, (uint16_t)v); }

#ifdef __cplusplus
}
#endif
#endif
