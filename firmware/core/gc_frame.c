#include "gc_frame.h"

#include <string.h>

#include "gc_crc16.h"

void gc_parser_init(gc_parser_t *p) { memset(p, 0, sizeof *p); }

static void drop(gc_parser_t *p, uint8_t k) {
  memmove(p->buf, p->buf + k, (size_t)(p->n - k));
  p->n = (uint8_t)(p->n - k);
}

/* Try to take one frame off the front of the buffer. 1: frame in out; 0: need more bytes. */
static int scan(gc_parser_t *p, gc_frame_t *out) {
  for (;;) {
    uint8_t skip = 0;
    while (skip < p->n && p->buf[skip] != GC_FRAME_HEAD) ++skip;
    if (skip) {
      p->garbage_bytes += skip;
      drop(p, skip);
    }
    if (p->n < 2) return 0;
    uint8_t len = p->buf[1];
    if (len < 1 || len > GC_FRAME_MAX_LEN) {
      ++p->frame_errors;
      drop(p, 1);
      continue;
    }
    uint8_t total = (uint8_t)(len + GC_FRAME_OVERHEAD);
    if (p->n < total) return 0;
    if (p->buf[total - 1] != GC_FRAME_TAIL) {
      ++p->frame_errors;
      drop(p, 1);
      continue;
    }
    uint16_t crc = gc_crc16(p->buf + 2, len);
    if (p->buf[2 + len] != (uint8_t)(crc >> 8) || p->buf[3 + len] != (uint8_t)crc) {
      ++p->crc_errors;
      drop(p, 1);
      continue;
    }
    out->cmd = p->buf[2];
    out->payload_len = (uint8_t)(len - 1);
    memcpy(out->payload, p->buf + 3, out->payload_len);
    ++p->frames_ok;
    drop(p, total);
    return 1;
  }
}

size_t gc_parser_feed(gc_parser_t *p, const uint8_t *data, size_t n, gc_frame_cb on_frame,
                      void *ctx) {
  size_t found = 0;
  gc_frame_t frame;
  for (size_t i = 0; i < n; ++i) {
    /* scan() leaves fewer bytes than the frame it waits for (at most 69), so this never
     * overflows; the check keeps that true even if the invariant were broken. */
    if (p->n >= GC_FRAME_MAX_BYTES) {
      ++p->frame_errors;
      drop(p, 1);
    }
    p->buf[p->n++] = data[i];
    while (scan(p, &frame)) {
      ++found;
      if (on_frame) on_frame(ctx, &frame);
    }
  }
  return found;
}

size_t gc_frame_build(uint8_t cmd, const uint8_t *payload, size_t payload_len, uint8_t *out,
                      size_t cap) {
  if (payload_len > GC_FRAME_MAX_PAYLOAD) return 0;
  size_t total = payload_len + 1 + GC_FRAME_OVERHEAD;
  if (total > cap) return 0;
  out[0] = GC_FRAME_HEAD;
  out[1] = (uint8_t)(payload_len + 1);
  out[2] = cmd;
  if (payload_len) memcpy(out + 3, payload, payload_len);
  uint16_t crc = gc_crc16(out + 2, payload_len + 1);
  out[3 + payload_len] = (uint8_t)(crc >> 8);
  out[4 + payload_len] = (uint8_t)crc;
  out[5 + payload_len] = GC_FRAME_TAIL;
  return total;
}
