/* The firmware core's vector tests in portable C99, for a microcontroller (and any host): every
 * case of the tests/vectors JSON files that the host's GoogleTest suites check (firmware/tests), compiled
 * in from gc_vectors.h (scripts/vectors_to_c.py). Byte outputs must match exactly; decoded
 * doubles as the host tests require (within 4 ulp, or 1e-12 for reply decoding). Prints one line
 * per failure and a closing "N passed, N failed" line; returns the failure count. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "gc_crc16.h"
#include "gc_firmware.h"
#include "gc_frame.h"
#include "gc_mit.h"
#include "gc_vectors.h"
#include "test_vectors.h"

static unsigned passed, failed;

static void check(int ok, const char *what, const char *name, unsigned index) {
  if (ok) {
    ++passed;
  } else {
    ++failed;
    printf("FAIL %s: %s (case %u)\n", what, name, index);
  }
}

static int same_bytes(const uint8_t *a, size_t na, const uint8_t *b, size_t nb) {
  return na == nb && (na == 0 || memcmp(a, b, na) == 0);
}

/* GoogleTest's EXPECT_DOUBLE_EQ: within 4 units in the last place. */
static int ulp_eq(double a, double b) {
  int64_t ia, ib;
  if (a == b) return 1;
  if (isnan(a) || isnan(b)) return 0;
  memcpy(&ia, &a, sizeof ia);
  memcpy(&ib, &b, sizeof ib);
  if (ia < 0) ia = INT64_MIN - ia;
  if (ib < 0) ib = INT64_MIN - ib;
  return (ia > ib ? ia - ib : ib - ia) <= 4;
}

static void test_crc(void) {
  unsigned i;
  for (i = 0; i < GCV_N_CRC; ++i)
    check(gc_crc16(gcv_crc[i].data, gcv_crc[i].len) == gcv_crc[i].crc, "crc16", "vector", i);
}

static void test_frame_build(void) {
  unsigned i;
  for (i = 0; i < GCV_N_FRAMES; ++i) {
    const gcv_build_t *v = &gcv_frames[i];
    uint8_t out[GC_FRAME_MAX_BYTES];
    size_t n = gc_frame_build(v->cmd, v->payload, v->payload_len, out, sizeof out);
    check(same_bytes(out, n, v->frame, v->frame_len), "frame build", v->name, i);
  }
}

typedef struct {
  gc_frame_t frames[16];
  size_t n;
  int overflow;
} collected_t;

static void collect(void *ctx, const gc_frame_t *f) {
  collected_t *c = (collected_t *)ctx;
  if (c->n < sizeof c->frames / sizeof c->frames[0]) c->frames[c->n++] = *f;
  else c->overflow = 1;
}

/* The whole stream at once and split at every position into two reads, as the host test does. */
static void test_parser_streams(void) {
  unsigned i;
  for (i = 0; i < GCV_N_STREAMS; ++i) {
    const gcv_stream_t *v = &gcv_streams[i];
    size_t split, k;
    for (split = 0; split <= v->len; ++split) {
      gc_parser_t p;
      collected_t c;
      int ok;
      memset(&c, 0, sizeof c);
      gc_parser_init(&p);
      gc_parser_feed(&p, v->stream, split, collect, &c);
      gc_parser_feed(&p, v->stream + split, v->len - split, collect, &c);
      ok = !c.overflow && c.n == v->n_frames && p.crc_errors == v->crc_errors &&
           p.frame_errors == v->frame_errors;
      for (k = 0; ok && k < c.n; ++k)
        ok = c.frames[k].cmd == v->frames[k].cmd &&
             same_bytes(c.frames[k].payload, c.frames[k].payload_len, v->frames[k].payload,
                        v->frames[k].payload_len);
      check(ok, "parser stream", v->name, i);
    }
  }
}

static void test_session(void) {
  static gc_fw_t fw; /* static: the MCU's stack is small, the firmware state is not */
  static uint8_t out[GC_TX_CAPACITY];
  unsigned i;
  gc_fw_init(&fw, 0);
  for (i = 0; i < GCV_N_SESSION; ++i) {
    const gcv_step_t *s = &gcv_session[i];
    size_t n;
    gc_fw_receive(&fw, s->rx, s->rx_len, s->now_us);
    n = gc_fw_take_tx(&fw, out, sizeof out);
    check(same_bytes(out, n, s->tx, s->tx_len), "uart session", s->name, i);
  }
}

static void test_mit_scaling(void) {
  unsigned i;
  for (i = 0; i < GCV_N_SCALING; ++i) {
    const gcv_scaling_t *s = &gcv_scaling[i];
    if (s->has_x)
      check(gc_mit_float_to_uint(s->x, s->min, s->max, s->bits) == s->u, "mit float_to_uint", "scaling", i);
    else
      check(ulp_eq(gc_mit_uint_to_float(s->u, s->min, s->max, s->bits), s->decoded), "mit uint_to_float",
            "scaling", i);
  }
}

static void test_mit_commands(void) {
  unsigned i;
  for (i = 0; i < GCV_N_COMMANDS; ++i) {
    const gcv_command_t *c = &gcv_commands[i];
    uint8_t out[8];
    gc_mit_cmd_t back;
    gc_mit_pack_cmd(c->profile, &gcv_range, &c->cmd, out);
    check(same_bytes(out, 8, c->data, c->len), "mit pack command", "command", i);
    gc_mit_unpack_cmd(c->profile, &gcv_range, c->data, &back);
    check(ulp_eq(back.p, c->decoded[0]) && ulp_eq(back.v, c->decoded[1]) && ulp_eq(back.kp, c->decoded[2]) &&
              ulp_eq(back.kd, c->decoded[3]) && ulp_eq(back.t, c->decoded[4]),
          "mit unpack command", "command", i);
  }
}

static void test_mit_replies(void) {
  unsigned i;
  uint8_t five[5] = {0};
  uint8_t id;
  gc_mit_reply_t s;
  for (i = 0; i < GCV_N_REPLIES; ++i) {
    const gcv_reply_t *c = &gcv_replies[i];
    uint8_t out[8];
    gc_mit_reply_t back;
    unsigned dlc = gc_mit_pack_reply(c->profile, &gcv_range, c->motor_id, &c->state, c->long_reply, out);
    check(same_bytes(out, dlc, c->data, c->len), "mit pack reply", "reply", i);
    check(gc_mit_unpack_reply(c->profile, &gcv_range, out, dlc, &id, &back) == 0 &&
              fabs(back.p - c->decoded[0]) <= 1e-12 && fabs(back.v - c->decoded[1]) <= 1e-12 &&
              fabs(back.t - c->decoded[2]) <= 1e-12,
          "mit unpack reply", "reply", i);
  }
  check(gc_mit_unpack_reply(GC_MIT_LEGACY, &gcv_range, five, 5, &id, &s) == -1, "mit reply of 5 bytes",
        "rejected", 0);
}

static void test_mit_special(void) {
  unsigned i;
  for (i = 0; i < GCV_N_SPECIAL; ++i) {
    check(gc_mit_special(gcv_special[i].data, 8) == gcv_special[i].kind, "mit special", "kind", i);
    check(gc_mit_special(gcv_special[i].data, 7) == GC_MIT_SPECIAL_NONE, "mit special", "dlc 7", i);
  }
}

int gc_run_vector_tests(void) {
  passed = failed = 0;
  test_crc();
  test_frame_build();
  test_parser_streams();
  test_session();
  test_mit_scaling();
  test_mit_commands();
  test_mit_replies();
  test_mit_special();
  printf("firmware core vectors: %u crc, %u frames, %u streams, %u session steps, %u scaling, "
         "%u commands, %u replies, %u special\n",
         GCV_N_CRC, GCV_N_FRAMES, GCV_N_STREAMS, GCV_N_SESSION, GCV_N_SCALING, GCV_N_COMMANDS,
         GCV_N_REPLIES, GCV_N_SPECIAL);
  printf("%u passed, %u failed\n", passed, failed);
  return (int)failed;
}
