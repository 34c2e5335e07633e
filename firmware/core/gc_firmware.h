/* The knee exoskeleton's portable firmware logic for protocol v1 (docs/protocol.md): command
 * handler, state machine, watchdog, joint and rate limits, and a tick(now_us) controller step
 * meant to run at 1 kHz. C99, no heap, no OS calls, fixed buffers: the board's code feeds it the
 * UART bytes it receives and the joint measurement, and sends the reply bytes and applies the
 * torque it returns. All times are microseconds of a monotonic clock modulo 2^32. */
#ifndef GC_FIRMWARE_H
#define GC_FIRMWARE_H

#include <stddef.h>
#include <stdint.h>

#include "gc_frame.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Commands. */
enum {
  GC_CMD_PING = 0x01,
  GC_CMD_ENABLE = 0x02,
  GC_CMD_DISABLE = 0x03,
  GC_CMD_CLEAR_FAULTS = 0x04,
  GC_CMD_GET_STATUS = 0x05,
  GC_CMD_SET_TARGET = 0x10,
  GC_CMD_GET_CONFIG = 0x20,
  GC_CMD_SET_CONFIG = 0x21,
  GC_CMD_PONG = 0x81,
  GC_CMD_STATUS = 0x82,
  GC_CMD_TELEMETRY = 0x90,
  GC_CMD_CONFIG = 0xA1,
  GC_CMD_NACK = 0xEE
};

/* Payload sizes (bytes after CMD). */
enum {
  GC_LEN_PING = 4,
  GC_LEN_SET_TARGET = 11,
  GC_LEN_CONFIG = 8,
  GC_LEN_PONG = 8,
  GC_LEN_STATUS = 12,
  GC_LEN_TELEMETRY = 18,
  GC_LEN_NACK = 2
};

enum { GC_STATE_IDLE = 0, GC_STATE_ACTIVE = 1, GC_STATE_SAFE = 2, GC_STATE_FAULT = 3 };

enum {
  GC_FAULT_WATCHDOG = 1u << 0,
  GC_FAULT_JOINT_CLAMP = 1u << 1,
  GC_FAULT_RATE_CLAMP = 1u << 2,
  GC_FAULT_LINK = 1u << 3,
  GC_FAULT_OVER_TEMP = 1u << 4,
  GC_FAULT_TRACKING = 1u << 5,
  GC_FAULT_SENSOR = 1u << 6 /* a non-finite or implausible measurement: FAULT, zero torque */
};

enum {
  GC_NACK_UNKNOWN_CMD = 1,
  GC_NACK_BAD_LENGTH = 2,
  GC_NACK_NOT_ENABLED = 3,
  GC_NACK_OUT_OF_RANGE = 4,
  GC_NACK_STALE_SEQ = 5
};

/* The wire configuration (SET_CONFIG / CONFIG). Angles in 0.01 deg, rate in 0.01 deg/s. */
typedef struct {
  uint16_t watchdog_ms;
  int16_t min_angle_cdeg;
  int16_t max_angle_cdeg;
  uint16_t max_rate_cdps;
} gc_config_t;

/* Limits of a valid configuration: data, so a board can narrow them. */
typedef struct {
  uint16_t watchdog_ms_min, watchdog_ms_max;
  int16_t angle_cdeg_min, angle_cdeg_max;
  uint16_t max_rate_cdps_min;
} gc_config_limits_t;

/* Controller tuning of this board: not on the wire. */
typedef struct {
  float kp_nm_per_deg;
  float kd_nm_s_per_deg;
  float torque_limit_nm;
  float safe_damping_nm_s_per_deg; /* SAFE: damping only, the joint follows the wearer */
  float over_temp_c;
  float tracking_error_deg;        /* |setpoint - angle| above this ... */
  uint32_t tracking_error_us;      /* ... for this long is a tracking fault */
  /* A measurement outside these bounds (or NaN/inf) is a sensor fault: no joint of a knee
   * exoskeleton reads there, so the encoder, its wiring or the ADC is broken. */
  float sensor_angle_min_deg, sensor_angle_max_deg;
  float sensor_velocity_max_dps;
  float sensor_torque_max_nm;
  float sensor_temp_min_c, sensor_temp_max_c;
} gc_gains_t;

typedef struct {
  float angle_deg;
  float velocity_dps;
  float torque_nm;
  float temperature_c;
} gc_measurement_t;

#define GC_TX_CAPACITY 512u
/* ENABLE accepts a joint this far (0.01 deg) outside [min_angle, max_angle] and starts the setpoint
 * at the nearest limit: a knee resting a degree past a limit (overshoot, sensor offset) must not
 * make the device unusable, and the step is bounded by this margin. Farther out, NACK 4. The host
 * (gaitcast.limits.ENABLE_MARGIN_DEG) uses the same margin. */
#define GC_ENABLE_MARGIN_CDEG 200

typedef struct {
  gc_parser_t parser;
  gc_config_t config;
  gc_config_limits_t limits;
  gc_gains_t gains;
  gc_measurement_t meas;
  uint8_t state;
  uint8_t faults;
  /* sequence window */
  uint8_t seq_valid;
  uint16_t last_seq;
  /* target and rate-limited setpoint */
  float target_deg;
  float target_vel_dps;
  float setpoint_deg;
  float ref_vel_dps;
  uint32_t last_target_us;
  uint32_t last_tick_us;
  uint8_t have_tick;
  uint32_t tracking_since_us;
  uint8_t tracking_bad;
  uint32_t link_errors_seen;
  /* the latest accepted target waits for the next tick to be applied */
  uint8_t apply_pending;
  uint16_t pending_seq;
  uint32_t now_us; /* time of the bytes being handled */
  /* counters */
  uint32_t watchdog_trips;
  uint32_t targets_accepted;
  uint32_t nacks_sent;
  uint32_t tx_overflows;
  uint32_t sensor_faults;  /* ticks that carried a bad measurement */
  uint8_t meas_valid;      /* the latest measurement passed the sensor checks */
  /* reply bytes waiting to be sent */
  uint8_t tx[GC_TX_CAPACITY];
  size_t tx_len;
} gc_fw_t;

/* An applied target, reported by gc_fw_tick for the device-apply log. */
typedef struct {
  uint8_t applied;
  uint16_t seq;
  uint32_t t_apply_us;
} gc_apply_event_t;

void gc_config_default(gc_config_t *c);          /* 150 ms, 0..120 deg, 500 deg/s */
void gc_config_limits_default(gc_config_limits_t *l);
void gc_gains_default(gc_gains_t *g);
/* 1 when the configuration is valid under the limits (min < max, in range, rate > 0). */
int gc_config_valid(const gc_config_t *c, const gc_config_limits_t *l);
/* 1 when every field of m is finite and inside the gains' sensor bounds. */
int gc_measurement_valid(const gc_measurement_t *m, const gc_gains_t *g);

void gc_fw_init(gc_fw_t *fw, uint32_t now_us);
/* Handle received UART bytes (any split) at now_us; replies are appended to the tx buffer. */
void gc_fw_receive(gc_fw_t *fw, const uint8_t *data, size_t n, uint32_t now_us);
/* Copy up to cap reply bytes to out and remove them from the tx buffer. Returns bytes copied. */
size_t gc_fw_take_tx(gc_fw_t *fw, uint8_t *out, size_t cap);
/* Controller step: store the measurement, run watchdog/limits/faults, return the joint torque. */
float gc_fw_tick(gc_fw_t *fw, uint32_t now_us, const gc_measurement_t *m, gc_apply_event_t *ev);

#ifdef __cplusplus
}
#endif
#endif
