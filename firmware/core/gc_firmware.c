#include "gc_firmware.h"

#include <stdint.h>
#include <string.h>

/* ---- configuration ---------------------------------------------------------------------- */

void gc_config_default(gc_config_t *c) {
  c->watchdog_ms = 150; /* three missed 50 ms periods */
  /* The same defaults as the host's gaitcast.limits.DEFAULT_LIMITS (reasons written there); a test
   * checks that the two agree. */
  c->min_angle_cdeg = -500;  /* -5 deg: room for goniometer offset below the extension stop */
  c->max_angle_cdeg = 12000; /* 120 deg: the flexion stop of common knee orthoses */
  c->max_rate_cdps = 60000;  /* 600 deg/s: above a brisk walk's swing-phase knee velocity */
}

void gc_config_limits_default(gc_config_limits_t *l) {
  l->watchdog_ms_min = 10;
  l->watchdog_ms_max = 10000;
  l->angle_cdeg_min = -1000; /* -10 deg hyperextension */
  l->angle_cdeg_max = 15000; /* 150 deg flexion */
  l->max_rate_cdps_min = 100;
}

void gc_gains_default(gc_gains_t *g) {
  g->kp_nm_per_deg = 2.0f;
  g->kd_nm_s_per_deg = 0.05f;
  g->torque_limit_nm = 40.0f;
  g->safe_damping_nm_s_per_deg = 0.02f;
  g->over_temp_c = 80.0f;
  g->tracking_error_deg = 30.0f;
  g->tracking_error_us = 500000u;
  g->sensor_angle_min_deg = -45.0f;  /* well past any orthosis's hyperextension stop */
  g->sensor_angle_max_deg = 180.0f;  /* past full flexion (~160 deg) */
  g->sensor_velocity_max_dps = 3000.0f; /* ~3x a sprinting knee's swing velocity */
  g->sensor_torque_max_nm = 200.0f;  /* ~5x the actuator's limit */
  g->sensor_temp_min_c = -40.0f;
  g->sensor_temp_max_c = 200.0f;
}

static int finite_in(float x, float lo, float hi) { return x >= lo && x <= hi; } /* NaN: 0 */

int gc_measurement_valid(const gc_measurement_t *m, const gc_gains_t *g) {
  return finite_in(m->angle_deg, g->sensor_angle_min_deg, g->sensor_angle_max_deg) &&
         finite_in(m->velocity_dps, -g->sensor_velocity_max_dps, g->sensor_velocity_max_dps) &&
         finite_in(m->torque_nm, -g->sensor_torque_max_nm, g->sensor_torque_max_nm) &&
         finite_in(m->temperature_c, g->sensor_temp_min_c, g->sensor_temp_max_c);
}

int gc_config_valid(const gc_config_t *c, const gc_config_limits_t *l) {
  return c->watchdog_ms >= l->watchdog_ms_min && c->watchdog_ms <= l->watchdog_ms_max &&
         c->min_angle_cdeg < c->max_angle_cdeg && c->min_angle_cdeg >= l->angle_cdeg_min &&
         c->max_angle_cdeg <= l->angle_cdeg_max && c->max_rate_cdps >= l->max_rate_cdps_min;
}

void gc_fw_init(gc_fw_t *fw, uint32_t now_us) {
  memset(fw, 0, sizeof *fw);
  gc_parser_init(&fw->parser);
  gc_config_default(&fw->config);
  gc_config_limits_default(&fw->limits);
  gc_gains_default(&fw->gains);
  fw->meas.temperature_c = 25.0f;
  fw->meas_valid = 1;
  fw->state = GC_STATE_IDLE;
  fw->now_us = now_us;
  fw->last_tick_us = now_us;
}

/* ---- replies ---------------------------------------------------------------------------- */

static void send(gc_fw_t *fw, uint8_t cmd, const uint8_t *payload, size_t n) {
  size_t room = GC_TX_CAPACITY - fw->tx_len;
  size_t k = gc_frame_build(cmd, payload, n, fw->tx + fw->tx_len, room);
  if (k == 0) {
    ++fw->tx_overflows; /* the host sees a missing reply and retries */
    return;
  }
  fw->tx_len += k;
}

static void send_nack(gc_fw_t *fw, uint8_t cmd, uint8_t reason) {
  uint8_t p[GC_LEN_NACK] = {cmd, reason};
  ++fw->nacks_sent;
  send(fw, GC_CMD_NACK, p, sizeof p);
}

static void send_status(gc_fw_t *fw) {
  uint8_t p[GC_LEN_STATUS];
  p[0] = fw->state;
  p[1] = fw->faults;
  gc_put_u16(p + 2, (uint16_t)fw->parser.frames_ok);
  gc_put_u16(p + 4, (uint16_t)fw->parser.crc_errors);
  gc_put_u16(p + 6, (uint16_t)fw->parser.frame_errors);
  gc_put_u32(p + 8, fw->now_us);
  send(fw, GC_CMD_STATUS, p, sizeof p);
}

static void send_config(gc_fw_t *fw) {
  uint8_t p[GC_LEN_CONFIG];
  gc_put_u16(p, fw->config.watchdog_ms);
  gc_put_i16(p + 2, fw->config.min_angle_cdeg);
  gc_put_i16(p + 4, fw->config.max_angle_cdeg);
  gc_put_u16(p + 6, fw->config.max_rate_cdps);
  send(fw, GC_CMD_CONFIG, p, sizeof p);
}

static int16_t to_centi(float x) {
  float c = x * 100.0f;
  if (c != c) return INT16_MIN; /* NaN (a sensor fault): the most negative value, never a cast */
  if (c >= 32767.0f) return 32767;
  if (c <= -32768.0f) return -32768;
  return (int16_t)(c >= 0 ? c + 0.5f : c - 0.5f);
}

static void send_telemetry(gc_fw_t *fw, uint16_t seq, uint32_t t_emg_us) {
  uint8_t p[GC_LEN_TELEMETRY];
  gc_put_u16(p, seq);
  gc_put_u32(p + 2, t_emg_us);
  gc_put_u32(p + 6, fw->now_us);
  gc_put_i16(p + 10, to_centi(fw->meas.angle_deg));
  gc_put_i16(p + 12, to_centi(fw->meas.velocity_dps));
  gc_put_i16(p + 14, to_centi(fw->meas.torque_nm));
  p[16] = fw->state;
  p[17] = fw->faults;
  send(fw, GC_CMD_TELEMETRY, p, sizeof p);
}

static float clampf(float x, float lo, float hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* ---- commands --------------------------------------------------------------------------- */

static void enter_active(gc_fw_t *fw) {
  fw->state = GC_STATE_ACTIVE;
  fw->seq_valid = 0; /* ENABLE resets the sequence window */
  /* Start from where the joint is: the first target is rate-limited from here (no jump). */
  /* ENABLE checked the angle is within GC_ENABLE_MARGIN_CDEG of the limits; the clamp keeps the
   * setpoint exactly inside (a step of at most that margin). */
  fw->setpoint_deg = clampf(fw->meas.angle_deg, (float)fw->config.min_angle_cdeg / 100.0f,
                            (float)fw->config.max_angle_cdeg / 100.0f);
  fw->target_deg = fw->setpoint_deg;
  fw->target_vel_dps = 0.0f;
  fw->ref_vel_dps = 0.0f;
  fw->last_target_us = fw->now_us; /* the watchdog runs from ENABLE */
  fw->tracking_bad = 0;
  fw->apply_pending = 0;
}

static float absf(float x) { return x < 0 ? -x : x; }

static void handle_set_target(gc_fw_t *fw, const gc_frame_t *f) {
  if (f->payload_len != GC_LEN_SET_TARGET) {
    send_nack(fw, f->cmd, GC_NACK_BAD_LENGTH);
    return;
  }
  if (fw->state != GC_STATE_ACTIVE) {
    send_nack(fw, f->cmd, GC_NACK_NOT_ENABLED);
    return;
  }
  uint16_t seq = gc_get_u16(f->payload);
  /* RFC 1982 serial arithmetic on 16 bits: newer means 1..32767 ahead. */
  if (fw->seq_valid && (int16_t)(uint16_t)(seq - fw->last_seq) <= 0) {
    send_nack(fw, f->cmd, GC_NACK_STALE_SEQ);
    return;
  }
  uint32_t t_emg = gc_get_u32(f->payload + 2);
  int16_t angle_c = gc_get_i16(f->payload + 6);
  int16_t vel_c = gc_get_i16(f->payload + 8);
  uint8_t clamp = 0;
  if (angle_c < fw->config.min_angle_cdeg) {
    angle_c = fw->config.min_angle_cdeg;
    clamp |= GC_FAULT_JOINT_CLAMP;
  } else if (angle_c > fw->config.max_angle_cdeg) {
    angle_c = fw->config.max_angle_cdeg;
    clamp |= GC_FAULT_JOINT_CLAMP;
  }
  int32_t max_rate = fw->config.max_rate_cdps;
  int32_t v = vel_c;
  if (v > max_rate || v < -max_rate) clamp |= GC_FAULT_RATE_CLAMP;
  if (v > max_rate) v = max_rate;
  if (v < -max_rate) v = -max_rate;
  float angle = (float)angle_c / 100.0f;
  /* A step larger than max_rate allows since the previous target (or ENABLE) is rate-limited. */
  float prev = fw->seq_valid ? fw->target_deg : fw->setpoint_deg;
  uint32_t dt_us = (uint32_t)(fw->now_us - fw->last_target_us);
  if (dt_us < 1000u) dt_us = 1000u;
  float allowed = (float)max_rate / 100.0f * ((float)dt_us * 1e-6f);
  if (absf(angle - prev) > allowed + 0.005f) clamp |= GC_FAULT_RATE_CLAMP;

  fw->seq_valid = 1;
  fw->last_seq = seq;
  fw->target_deg = angle;
  fw->target_vel_dps = (float)v / 100.0f;
  fw->last_target_us = fw->now_us;
  fw->faults = (uint8_t)((fw->faults & ~(GC_FAULT_JOINT_CLAMP | GC_FAULT_RATE_CLAMP)) | clamp);
  fw->apply_pending = 1;
  fw->pending_seq = seq;
  ++fw->targets_accepted;
  send_telemetry(fw, seq, t_emg);
}

static void handle_set_config(gc_fw_t *fw, const gc_frame_t *f) {
  if (f->payload_len != GC_LEN_CONFIG) {
    send_nack(fw, f->cmd, GC_NACK_BAD_LENGTH);
    return;
  }
  if (fw->state != GC_STATE_IDLE) {
    send_nack(fw, f->cmd, GC_NACK_NOT_ENABLED);
    return;
  }
  gc_config_t c;
  c.watchdog_ms = gc_get_u16(f->payload);
  c.min_angle_cdeg = gc_get_i16(f->payload + 2);
  c.max_angle_cdeg = gc_get_i16(f->payload + 4);
  c.max_rate_cdps = gc_get_u16(f->payload + 6);
  if (!gc_config_valid(&c, &fw->limits)) {
    send_nack(fw, f->cmd, GC_NACK_OUT_OF_RANGE);
    return;
  }
  fw->config = c;
  send_config(fw);
}

static void on_frame(void *ctx, const gc_frame_t *f) {
  gc_fw_t *fw = (gc_fw_t *)ctx;
  switch (f->cmd) {
    case GC_CMD_PING: {
      if (f->payload_len != GC_LEN_PING) {
        send_nack(fw, f->cmd, GC_NACK_BAD_LENGTH);
        return;
      }
      uint8_t p[GC_LEN_PONG];
      memcpy(p, f->payload, 4);
      gc_put_u32(p + 4, fw->now_us);
      send(fw, GC_CMD_PONG, p, sizeof p);
      return;
    }
    case GC_CMD_ENABLE:
    case GC_CMD_DISABLE:
    case GC_CMD_CLEAR_FAULTS:
    case GC_CMD_GET_STATUS:
    case GC_CMD_GET_CONFIG:
      if (f->payload_len != 0) {
        send_nack(fw, f->cmd, GC_NACK_BAD_LENGTH);
        return;
      }
      break;
    case GC_CMD_SET_TARGET:
      handle_set_target(fw, f);
      return;
    case GC_CMD_SET_CONFIG:
      handle_set_config(fw, f);
      return;
    default:
      send_nack(fw, f->cmd, GC_NACK_UNKNOWN_CMD);
      return;
  }
  switch (f->cmd) {
    case GC_CMD_ENABLE:
      /* From SAFE or FAULT only CLEAR_FAULTS leads back (to IDLE), then ENABLE. */
      if (fw->state == GC_STATE_SAFE || fw->state == GC_STATE_FAULT) {
        send_nack(fw, f->cmd, GC_NACK_NOT_ENABLED);
        return;
      }
      /* The setpoint starts at the measured angle: it must be a real angle inside the limits,
       * else the first tick would push the joint (or compute NaN). */
      if (!fw->meas_valid) {
        fw->state = GC_STATE_FAULT;
        fw->faults |= GC_FAULT_SENSOR;
        send_nack(fw, f->cmd, GC_NACK_NOT_ENABLED);
        return;
      }
      if (to_centi(fw->meas.angle_deg) < fw->config.min_angle_cdeg - GC_ENABLE_MARGIN_CDEG ||
          to_centi(fw->meas.angle_deg) > fw->config.max_angle_cdeg + GC_ENABLE_MARGIN_CDEG) {
        send_nack(fw, f->cmd, GC_NACK_OUT_OF_RANGE);
        return;
      }
      enter_active(fw);
      send_status(fw);
      return;
    case GC_CMD_DISABLE:
      if (fw->state == GC_STATE_ACTIVE) fw->state = GC_STATE_IDLE;
      send_status(fw);
      return;
    case GC_CMD_CLEAR_FAULTS:
      fw->faults = 0;
      fw->link_errors_seen = fw->parser.crc_errors + fw->parser.frame_errors;
      if (fw->state == GC_STATE_SAFE || fw->state == GC_STATE_FAULT) fw->state = GC_STATE_IDLE;
      if (!fw->meas_valid) { /* the sensor still lies: the fault stays */
        fw->state = GC_STATE_FAULT;
        fw->faults = GC_FAULT_SENSOR;
      }
      send_status(fw);
      return;
    case GC_CMD_GET_STATUS:
      send_status(fw);
      return;
    default: /* GET_CONFIG */
      send_config(fw);
      return;
  }
}

void gc_fw_receive(gc_fw_t *fw, const uint8_t *data, size_t n, uint32_t now_us) {
  fw->now_us = now_us;
  gc_parser_feed(&fw->parser, data, n, on_frame, fw);
  uint32_t errs = fw->parser.crc_errors + fw->parser.frame_errors;
  if (errs != fw->link_errors_seen) {
    fw->faults |= GC_FAULT_LINK; /* informational: the state does not change */
    fw->link_errors_seen = errs;
  }
}

size_t gc_fw_take_tx(gc_fw_t *fw, uint8_t *out, size_t cap) {
  size_t k = fw->tx_len < cap ? fw->tx_len : cap;
  memcpy(out, fw->tx, k);
  memmove(fw->tx, fw->tx + k, fw->tx_len - k);
  fw->tx_len -= k;
  return k;
}

/* ---- controller step -------------------------------------------------------------------- */

float gc_fw_tick(gc_fw_t *fw, uint32_t now_us, const gc_measurement_t *m, gc_apply_event_t *ev) {
  float dt = fw->have_tick ? (float)(uint32_t)(now_us - fw->last_tick_us) * 1e-6f : 0.0f;
  fw->have_tick = 1;
  fw->last_tick_us = now_us;
  fw->now_us = now_us;
  fw->meas = *m;
  if (ev) ev->applied = 0;
  fw->meas_valid = (uint8_t)gc_measurement_valid(m, &fw->gains);
  if (!fw->meas_valid) {
    /* Any state: a controller fed a broken encoder must not act on it (zero torque). */
    fw->state = GC_STATE_FAULT;
    fw->faults |= GC_FAULT_SENSOR;
    ++fw->sensor_faults;
    fw->apply_pending = 0;
    return 0.0f;
  }

  if (m->temperature_c > fw->gains.over_temp_c && fw->state != GC_STATE_FAULT) {
    fw->state = GC_STATE_FAULT;
    fw->faults |= GC_FAULT_OVER_TEMP;
  }
  /* Signed: a tick stamped just before a target's receive time (ISR vs timer) is not a trip. */
  if (fw->state == GC_STATE_ACTIVE &&
      (int32_t)(uint32_t)(now_us - fw->last_target_us) > (int32_t)fw->config.watchdog_ms * 1000) {
    fw->state = GC_STATE_SAFE;
    fw->faults |= GC_FAULT_WATCHDOG;
    ++fw->watchdog_trips;
  }
  float torque = 0.0f;
  const gc_gains_t *g = &fw->gains;
  if (fw->state == GC_STATE_ACTIVE) {
    if (fw->apply_pending) {
      fw->apply_pending = 0;
      if (ev) {
        ev->applied = 1;
        ev->seq = fw->pending_seq;
        ev->t_apply_us = now_us;
      }
    }
    float rate = (float)fw->config.max_rate_cdps / 100.0f;
    float step = rate * dt;
    float err = fw->target_deg - fw->setpoint_deg;
    if (err > step) {
      fw->setpoint_deg += step;
      fw->ref_vel_dps = rate;
    } else if (err < -step) {
      fw->setpoint_deg -= step;
      fw->ref_vel_dps = -rate;
    } else {
      fw->setpoint_deg = fw->target_deg;
      fw->ref_vel_dps = fw->target_vel_dps;
    }
    float e = fw->setpoint_deg - m->angle_deg;
    if (absf(e) > g->tracking_error_deg) {
      if (!fw->tracking_bad) {
        fw->tracking_bad = 1;
        fw->tracking_since_us = now_us;
      } else if ((uint32_t)(now_us - fw->tracking_since_us) > g->tracking_error_us) {
        fw->state = GC_STATE_FAULT;
        fw->faults |= GC_FAULT_TRACKING;
        return 0.0f;
      }
    } else {
      fw->tracking_bad = 0;
    }
    torque = g->kp_nm_per_deg * e + g->kd_nm_s_per_deg * (fw->ref_vel_dps - m->velocity_dps);
  } else if (fw->state == GC_STATE_SAFE) {
    torque = -g->safe_damping_nm_s_per_deg * m->velocity_dps;
  }
  if (torque != torque) return 0.0f; /* unreachable with a valid measurement; never NaN out */
  return clampf(torque, -g->torque_limit_nm, g->torque_limit_nm);
}
