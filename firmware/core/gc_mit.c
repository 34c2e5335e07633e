#include "gc_mit.h"

#include <math.h>
#include <string.h>

uint32_t gc_mit_float_to_uint(double x, double min, double max, unsigned bits) {
  double top = (double)((1u << bits) - 1u);
  if (!(x > min)) x = min; /* also catches NaN */
  if (x > max) x = max;
  double u = floor((x - min) * top / (max - min) + 0.5);
  if (u > top) u = top;
  return (uint32_t)u;
}

double gc_mit_uint_to_float(uint32_t u, double min, double max, unsigned bits) {
  double top = (double)((1u << bits) - 1u);
  return (double)u * (max - min) / top + min;
}

#define U(x, lo, hi, n) gc_mit_float_to_uint((x), (lo), (hi), (n))
#define F(u, lo, hi, n) gc_mit_uint_to_float((u), (lo), (hi), (n))

void gc_mit_pack_cmd(int profile, const gc_mit_range_t *r, const gc_mit_cmd_t *c, uint8_t out[8]) {
  uint32_t p = U(c->p, r->p_min, r->p_max, 16), v = U(c->v, r->v_min, r->v_max, 12);
  uint32_t kp = U(c->kp, r->kp_min, r->kp_max, 12), kd = U(c->kd, r->kd_min, r->kd_max, 12);
  uint32_t t = U(c->t, r->t_min, r->t_max, 12);
  if (profile == GC_MIT_CUBEMARS_V3) {
    out[0] = (uint8_t)(kp >> 4);
    out[1] = (uint8_t)(((kp & 0xF) << 4) | (kd >> 8));
    out[2] = (uint8_t)kd;
    out[3] = (uint8_t)(p >> 8);
    out[4] = (uint8_t)p;
    out[5] = (uint8_t)(v >> 4);
    out[6] = (uint8_t)(((v & 0xF) << 4) | (t >> 8));
    out[7] = (uint8_t)t;
  } else {
    out[0] = (uint8_t)(p >> 8);
    out[1] = (uint8_t)p;
    out[2] = (uint8_t)(v >> 4);
    out[3] = (uint8_t)(((v & 0xF) << 4) | (kp >> 8));
    out[4] = (uint8_t)kp;
    out[5] = (uint8_t)(kd >> 4);
    out[6] = (uint8_t)(((kd & 0xF) << 4) | (t >> 8));
    out[7] = (uint8_t)t;
  }
}

void gc_mit_unpack_cmd(int profile, const gc_mit_range_t *r, const uint8_t in[8], gc_mit_cmd_t *c) {
  uint32_t p, v, kp, kd, t;
  if (profile == GC_MIT_CUBEMARS_V3) {
    kp = ((uint32_t)in[0] << 4) | (in[1] >> 4);
    kd = ((uint32_t)(in[1] & 0xF) << 8) | in[2];
    p = ((uint32_t)in[3] << 8) | in[4];
    v = ((uint32_t)in[5] << 4) | (in[6] >> 4);
    t = ((uint32_t)(in[6] & 0xF) << 8) | in[7];
  } else {
    p = ((uint32_t)in[0] << 8) | in[1];
    v = ((uint32_t)in[2] << 4) | (in[3] >> 4);
    kp = ((uint32_t)(in[3] & 0xF) << 8) | in[4];
    kd = ((uint32_t)in[5] << 4) | (in[6] >> 4);
    t = ((uint32_t)(in[6] & 0xF) << 8) | in[7];
  }
  c->p = F(p, r->p_min, r->p_max, 16);
  c->v = F(v, r->v_min, r->v_max, 12);
  c->kp = F(kp, r->kp_min, r->kp_max, 12);
  c->kd = F(kd, r->kd_min, r->kd_max, 12);
  c->t = F(t, r->t_min, r->t_max, 12);
}

static const double kRadToDeg = 57.29577951308232;

static int16_t sat16(double x) {
  if (x != x) return 0; /* NaN: never cast */
  double r = floor(x + 0.5);
  if (r > 32767.0) return 32767;
  if (r < -32768.0) return -32768;
  return (int16_t)r;
}

unsigned gc_mit_pack_reply(int profile, const gc_mit_range_t *r, uint8_t motor_id,
                           const gc_mit_reply_t *s, int legacy_long, uint8_t out[8]) {
  double temp = s->temperature_c == s->temperature_c ? floor(s->temperature_c + 0.5) : 0.0;
  if (profile == GC_MIT_CUBEMARS_V3) {
    double erpm = s->v * 60.0 / (2.0 * 3.141592653589793) * r->gear_ratio * r->pole_pairs;
    double amps = s->t / r->kt_nm_per_a;
    int16_t p = sat16(s->p * kRadToDeg * 10.0), v = sat16(erpm / 10.0), i = sat16(amps * 100.0);
    out[0] = (uint8_t)((uint16_t)p >> 8);
    out[1] = (uint8_t)p;
    out[2] = (uint8_t)((uint16_t)v >> 8);
    out[3] = (uint8_t)v;
    out[4] = (uint8_t)((uint16_t)i >> 8);
    out[5] = (uint8_t)i;
    out[6] = (uint8_t)(int8_t)(temp > 127 ? 127 : (temp < -128 ? -128 : temp));
    out[7] = s->error;
    return 8;
  }
  uint32_t p = U(s->p, r->p_min, r->p_max, 16), v = U(s->v, r->v_min, r->v_max, 12);
  uint32_t i = U(s->t, r->t_min, r->t_max, 12);
  out[0] = motor_id;
  out[1] = (uint8_t)(p >> 8);
  out[2] = (uint8_t)p;
  out[3] = (uint8_t)(v >> 4);
  out[4] = (uint8_t)(((v & 0xF) << 4) | (i >> 8));
  out[5] = (uint8_t)i;
  if (!legacy_long) return 6;
  double t40 = temp + 40.0; /* temperature byte: degC + 40 */
  out[6] = (uint8_t)(t40 < 0 ? 0 : (t40 > 255 ? 255 : t40));
  out[7] = s->error;
  return 8;
}

int gc_mit_unpack_reply(int profile, const gc_mit_range_t *r, const uint8_t *in, unsigned dlc,
                        uint8_t *motor_id, gc_mit_reply_t *s) {
  if (profile == GC_MIT_CUBEMARS_V3) {
    if (dlc != 8) return -1;
    int16_t p = (int16_t)(((uint16_t)in[0] << 8) | in[1]);
    int16_t v = (int16_t)(((uint16_t)in[2] << 8) | in[3]);
    int16_t i = (int16_t)(((uint16_t)in[4] << 8) | in[5]);
    s->p = (double)p / 10.0 / kRadToDeg;
    s->v = (double)v * 10.0 * 2.0 * 3.141592653589793 / 60.0 / (r->gear_ratio * r->pole_pairs);
    s->t = (double)i / 100.0 * r->kt_nm_per_a;
    s->temperature_c = (double)(int8_t)in[6];
    s->error = in[7];
    return 0;
  }
  if (dlc != 6 && dlc != 8) return -1;
  *motor_id = in[0];
  uint32_t p = ((uint32_t)in[1] << 8) | in[2];
  uint32_t v = ((uint32_t)in[3] << 4) | (in[4] >> 4);
  uint32_t i = ((uint32_t)(in[4] & 0xF) << 8) | in[5];
  s->p = F(p, r->p_min, r->p_max, 16);
  s->v = F(v, r->v_min, r->v_max, 12);
  s->t = F(i, r->t_min, r->t_max, 12);
  s->temperature_c = dlc == 8 ? (double)in[6] - 40.0 : 0.0;
  s->error = dlc == 8 ? in[7] : 0;
  return 0;
}

int gc_mit_special(const uint8_t *in, unsigned dlc) {
  if (dlc != 8) return GC_MIT_SPECIAL_NONE;
  for (int k = 0; k < 7; ++k)
    if (in[k] != 0xFF) return GC_MIT_SPECIAL_NONE;
  switch (in[7]) {
    case 0xFC: return GC_MIT_ENTER;
    case 0xFD: return GC_MIT_EXIT;
    case 0xFE: return GC_MIT_ZERO;
    default: return GC_MIT_SPECIAL_NONE;
  }
}

uint32_t gc_mit_cmd_id(int profile, uint8_t motor_id) {
  return profile == GC_MIT_CUBEMARS_V3 ? ((uint32_t)8 << 8) | motor_id : motor_id;
}

uint32_t gc_mit_reply_id(int profile, uint8_t motor_id) {
  return profile == GC_MIT_CUBEMARS_V3 ? ((uint32_t)0x29 << 8) | motor_id : 0u;
}

void gc_mit_motor_init(gc_mit_motor_t *m, int profile, const gc_mit_range_t *r, uint8_t motor_id,
                       uint32_t timeout_us, uint32_t now_us) {
  memset(m, 0, sizeof *m);
  m->range = *r;
  m->profile = profile;
  m->motor_id = motor_id;
  m->timeout_us = timeout_us;
  m->last_cmd_us = now_us;
}

int gc_mit_motor_receive(gc_mit_motor_t *m, const uint8_t *data, unsigned dlc, double pos_rad,
                         uint32_t now_us) {
  switch (gc_mit_special(data, dlc)) {
    case GC_MIT_ENTER:
      m->motor_mode = 1;
      m->encoder_fault = 0; /* re-checked at the next torque step */
      memset(&m->cmd, 0, sizeof m->cmd);
      m->last_cmd_us = now_us;
      m->timed_out = 0;
      return 1;
    case GC_MIT_EXIT:
      m->motor_mode = 0;
      memset(&m->cmd, 0, sizeof m->cmd);
      return 1;
    case GC_MIT_ZERO:
      /* A broken encoder's reading is not a zero. */
      if (pos_rad >= -GC_MIT_SENSOR_MAX_POS_RAD && pos_rad <= GC_MIT_SENSOR_MAX_POS_RAD)
        m->zero_offset_rad = pos_rad;
      else
        m->encoder_fault = 1;
      return 1;
    default:
      break;
  }
  if (dlc != 8) return 0; /* not a command: ignored, as motor firmware does */
  gc_mit_unpack_cmd(m->profile, &m->range, data, &m->cmd);
  m->last_cmd_us = now_us;
  m->timed_out = 0;
  return 1;
}

double gc_mit_motor_torque(gc_mit_motor_t *m, double pos_rad, double vel_rad_s, uint32_t now_us) {
  if (!(pos_rad >= -GC_MIT_SENSOR_MAX_POS_RAD && pos_rad <= GC_MIT_SENSOR_MAX_POS_RAD &&
        vel_rad_s >= -GC_MIT_SENSOR_MAX_VEL_RAD_S && vel_rad_s <= GC_MIT_SENSOR_MAX_VEL_RAD_S)) {
    m->encoder_fault = 1; /* also NaN: a PD law on a broken encoder is not applied */
    ++m->encoder_faults;
  }
  if (!m->motor_mode || m->encoder_fault) return 0.0;
  if (!m->timed_out && (uint32_t)(now_us - m->last_cmd_us) > m->timeout_us) {
    m->timed_out = 1;
    m->timed_out_at_us = now_us;
    ++m->timeouts;
    memset(&m->cmd, 0, sizeof m->cmd); /* Kp = Kd = tau = 0 */
  }
  const gc_mit_cmd_t *c = &m->cmd;
  double p = pos_rad - m->zero_offset_rad;
  double t = c->kp * (c->p - p) + c->kd * (c->v - vel_rad_s) + c->t;
  if (t != t) return 0.0;
  if (t > m->range.t_max) t = m->range.t_max;
  if (t < m->range.t_min) t = m->range.t_min;
  return t;
}

unsigned gc_mit_motor_reply(const gc_mit_motor_t *m, double pos_rad, double vel_rad_s,
                            double torque_nm, double temperature_c, double over_temp_c,
                            int legacy_long, uint8_t out[8]) {
  gc_mit_reply_t rep;
  rep.p = pos_rad - m->zero_offset_rad;
  rep.v = vel_rad_s;
  rep.t = torque_nm;
  rep.temperature_c = temperature_c;
  rep.error = m->encoder_fault ? (uint8_t)GC_MIT_ERROR_ENCODER
              : (temperature_c > over_temp_c ? (uint8_t)GC_MIT_ERROR_OVER_TEMP
                                             : (uint8_t)GC_MIT_ERROR_NONE);
  return gc_mit_pack_reply(m->profile, &m->range, m->motor_id, &rep, legacy_long, out);
}
