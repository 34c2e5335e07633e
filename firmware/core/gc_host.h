/* The host side of protocol v1 payloads (docs/protocol.md §2): what gaitcast-rt sends and how it
 * reads the device's answers. The device side is gc_firmware.c; both use gc_frame for framing, so
 * the wire format has one implementation. C99, no heap, no OS calls. */
#ifndef GC_HOST_H
#define GC_HOST_H

#include <stddef.h>
#include <stdint.h>

#include "gc_firmware.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Degrees (deg/s, N m) to the wire's 0.01 units: rounded half to even (as Python's round()),
 * saturated to int16; NaN gives 0. */
int16_t gc_host_centi(double x);

/* SET_TARGET payload (11 bytes). */
void gc_host_pack_target(uint16_t seq, uint32_t t_emg_us, double angle_deg, double velocity_dps,
                         uint8_t flags, uint8_t out[GC_LEN_SET_TARGET]);
/* SET_CONFIG payload (8 bytes) from degrees; max_rate saturated to 0..655.35 deg/s. */
void gc_host_pack_config(uint16_t watchdog_ms, double min_deg, double max_deg, double max_rate_dps,
                         uint8_t out[GC_LEN_CONFIG]);

typedef struct {
  uint16_t seq;
  uint32_t t_emg_us, t_rx_us;
  double angle_deg, velocity_dps, torque_nm;
  uint8_t state, faults;
} gc_telemetry_t;

typedef struct {
  uint8_t state, faults;
  uint16_t rx_ok, rx_crc_errors, rx_frame_errors;
  uint32_t device_time_us;
} gc_status_t;

typedef struct {
  uint32_t token, device_time_us;
} gc_pong_t;

typedef struct {
  uint16_t watchdog_ms;
  double min_angle_deg, max_angle_deg, max_rate_dps;
} gc_host_config_t;

typedef struct {
  uint8_t cmd, reason;
} gc_nack_t;

/* Each returns 0, or -1 when the frame is not that reply or its payload size is wrong. */
int gc_host_parse_telemetry(const gc_frame_t *f, gc_telemetry_t *out);
int gc_host_parse_status(const gc_frame_t *f, gc_status_t *out);
int gc_host_parse_pong(const gc_frame_t *f, gc_pong_t *out);
int gc_host_parse_config(const gc_frame_t *f, gc_host_config_t *out);
int gc_host_parse_nack(const gc_frame_t *f, gc_nack_t *out);

#ifdef __cplusplus
}
#endif
#endif
