#include "gc_host.h"

#include <math.h>

int16_t gc_host_centi(double x) {
  double c = nearbyint(x * 100.0); /* default rounding: to nearest, ties to even */
  if (!(c == c)) return 0;
  if (c > 32767.0) return 32767;
  if (c < -32768.0) return -32768;
  return (int16_t)c;
}

void gc_host_pack_target(uint16_t seq, uint32_t t_emg_us, double angle_deg, double velocity_dps,
                         uint8_t flags, uint8_t out[GC_LEN_SET_TARGET]) {
  gc_put_u16(out, seq);
  gc_put_u32(out + 2, t_emg_us);
  gc_put_i16(out + 6, gc_host_centi(angle_deg));
  gc_put_i16(out + 8, gc_host_centi(velocity_dps));
  out[10] = flags;
}

void gc_host_pack_config(uint16_t watchdog_ms, double min_deg, double max_deg, double max_rate_dps,
                         uint8_t out[GC_LEN_CONFIG]) {
  double r = nearbyint(max_rate_dps * 100.0);
  if (!(r > 0.0)) r = 0.0;
  if (r > 65535.0) r = 65535.0;
  gc_put_u16(out, watchdog_ms);
  gc_put_i16(out + 2, gc_host_centi(min_deg));
  gc_put_i16(out + 4, gc_host_centi(max_deg));
  gc_put_u16(out + 6, (uint16_t)r);
}

static int is(const gc_frame_t *f, uint8_t cmd, uint8_t len) {
  return f->cmd == cmd && f->payload_len == len;
}

int gc_host_parse_telemetry(const gc_frame_t *f, gc_telemetry_t *out) {
  const uint8_t *p = f->payload;
  if (!is(f, GC_CMD_TELEMETRY, GC_LEN_TELEMETRY)) return -1;
  out->seq = gc_get_u16(p);
  out->t_emg_us = gc_get_u32(p + 2);
  out->t_rx_us = gc_get_u32(p + 6);
  out->angle_deg = gc_get_i16(p + 10) / 100.0;
  out->velocity_dps = gc_get_i16(p + 12) / 100.0;
  out->torque_nm = gc_get_i16(p + 14) / 100.0;
  out->state = p[16];
  out->faults = p[17];
  return 0;
}

int gc_host_parse_status(const gc_frame_t *f, gc_status_t *out) {
  const uint8_t *p = f->payload;
  if (!is(f, GC_CMD_STATUS, GC_LEN_STATUS)) return -1;
  out->state = p[0];
  out->faults = p[1];
  out->rx_ok = gc_get_u16(p + 2);
  out->rx_crc_errors = gc_get_u16(p + 4);
  out->rx_frame_errors = gc_get_u16(p + 6);
  out->device_time_us = gc_get_u32(p + 8);
  return 0;
}

int gc_host_parse_pong(const gc_frame_t *f, gc_pong_t *out) {
  if (!is(f, GC_CMD_PONG, GC_LEN_PONG)) return -1;
  out->token = gc_get_u32(f->payload);
  out->device_time_us = gc_get_u32(f->payload + 4);
  return 0;
}

int gc_host_parse_config(const gc_frame_t *f, gc_host_config_t *out) {
  const uint8_t *p = f->payload;
  if (!is(f, GC_CMD_CONFIG, GC_LEN_CONFIG)) return -1;
  out->watchdog_ms = gc_get_u16(p);
  out->min_angle_deg = gc_get_i16(p + 2) / 100.0;
  out->max_angle_deg = gc_get_i16(p + 4) / 100.0;
  out->max_rate_dps = gc_get_u16(p + 6) / 100.0;
  return 0;
}

int gc_host_parse_nack(const gc_frame_t *f, gc_nack_t *out) {
  if (!is(f, GC_CMD_NACK, GC_LEN_NACK)) return -1;
  out->cmd = f->payload[0];
  out->reason = f->payload[1];
  return 0;
}
