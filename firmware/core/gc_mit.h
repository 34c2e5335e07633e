/* MIT mode of AK-series actuators on CAN (the simulated actuator's side; the host side is
 * gaitcast.link.mit). Two profiles:
 *   legacy      mini-cheetah firmware (TMotor AK v1/v2): standard 11-bit ID = motor ID,
 *               command p16 v12 kp12 kd12 t12 (position first), reply id p16 v12 i12 [temp err];
 *   cubemars_v3 AK manual V3.0.1: extended ID (8 << 8) | motor ID, command kp12 kd12 p16 v12 t12
 *               (Kp first), reply = the 8-byte upload message: int16 pos 0.1 deg, int16 speed
 *               10 ERPM, int16 current 0.01 A, int8 temperature, u8 error.
 * Scaling (both profiles): clamp x to [min, max], u = round((x - min)(2^n - 1)/(max - min));
 * decode x = u (max - min)/(2^n - 1) + min. The same span both ways, so both ends round-trip. */
#ifndef GC_MIT_H
#define GC_MIT_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
  double p_min, p_max;   /* rad */
  double v_min, v_max;   /* rad/s */
  double t_min, t_max;   /* N m */
  double kp_min, kp_max; /* N m / rad */
  double kd_min, kd_max; /* N m s / rad */
  double pole_pairs;     /* cubemars_v3 upload message: speed in electrical RPM */
  double gear_ratio;     /* internal reduction of the actuator */
  double kt_nm_per_a;    /* output torque per phase amp, for the upload message's current */
} gc_mit_range_t;

typedef struct {
  double p, v, kp, kd, t;
} gc_mit_cmd_t;

typedef struct {
  double p, v, t;       /* t: torque estimate */
  double temperature_c;
  uint8_t error;
} gc_mit_reply_t;

enum { GC_MIT_LEGACY = 0, GC_MIT_CUBEMARS_V3 = 1 };
enum { GC_MIT_SPECIAL_NONE = 0, GC_MIT_ENTER = 1, GC_MIT_EXIT = 2, GC_MIT_ZERO = 3 };

uint32_t gc_mit_float_to_uint(double x, double min, double max, unsigned bits);
double gc_mit_uint_to_float(uint32_t u, double min, double max, unsigned bits);

void gc_mit_pack_cmd(int profile, const gc_mit_range_t *r, const gc_mit_cmd_t *c, uint8_t out[8]);
void gc_mit_unpack_cmd(int profile, const gc_mit_range_t *r, const uint8_t in[8], gc_mit_cmd_t *c);
/* Reply bytes; returns the DLC (legacy: 6 or 8 with temperature and error; cubemars_v3: 8). */
unsigned gc_mit_pack_reply(int profile, const gc_mit_range_t *r, uint8_t motor_id,
                           const gc_mit_reply_t *s, int legacy_long, uint8_t out[8]);
/* 0 on success, -1 when the DLC is wrong for the profile. */
int gc_mit_unpack_reply(int profile, const gc_mit_range_t *r, const uint8_t *in, unsigned dlc,
                        uint8_t *motor_id, gc_mit_reply_t *s);
/* FF x7 FC / FD / FE: enter motor mode / exit / zero position. */
int gc_mit_special(const uint8_t *in, unsigned dlc);

/* CAN IDs. */
uint32_t gc_mit_cmd_id(int profile, uint8_t motor_id);   /* legacy: id; v3: (8 << 8) | id */
uint32_t gc_mit_reply_id(int profile, uint8_t motor_id); /* legacy: 0 (host); v3: (0x29 << 8) | id */

/* The actuator firmware behind MIT mode: motor mode on/off, zero, a command watchdog. */
typedef struct {
  gc_mit_range_t range;
  int profile;
  uint8_t motor_id;
  uint8_t motor_mode;       /* 1 after ENTER */
  gc_mit_cmd_t cmd;         /* latest command; zeroed by EXIT or the watchdog */
  uint32_t last_cmd_us;
  uint32_t timeout_us;      /* no command for this long: zero torque, as motor firmware does */
  double zero_offset_rad;   /* set by ZERO */
  uint32_t timeouts;
  uint32_t timed_out_at_us; /* tick time of the latest timeout (for the watchdog measurement) */
  uint8_t timed_out;
  uint8_t encoder_fault;    /* a non-finite or implausible position/velocity: zero torque and
                               error 5 (encoder) in the reply, until the next ENTER */
  uint32_t encoder_faults;  /* torque steps that saw a bad measurement */
} gc_mit_motor_t;

enum { GC_MIT_ERROR_NONE = 0, GC_MIT_ERROR_OVER_TEMP = 1, GC_MIT_ERROR_ENCODER = 5 };
/* Bounds past which a measurement is a broken encoder (rad, rad/s at the actuator's output). */
#define GC_MIT_SENSOR_MAX_POS_RAD 1000.0
#define GC_MIT_SENSOR_MAX_VEL_RAD_S 1000.0

void gc_mit_motor_init(gc_mit_motor_t *m, int profile, const gc_mit_range_t *r, uint8_t motor_id,
                       uint32_t timeout_us, uint32_t now_us);
/* Handle one frame addressed to the motor at now_us; pos_rad is its current (unzeroed) position.
 * Returns 1 when the frame is answered with a reply (every frame to this motor is). */
int gc_mit_motor_receive(gc_mit_motor_t *m, const uint8_t *data, unsigned dlc, double pos_rad,
                         uint32_t now_us);
/* The motor's reply to a frame: position relative to its zero, error 5 while its encoder is
 * faulted, 1 above over_temp_c. Returns the DLC, as gc_mit_pack_reply. */
unsigned gc_mit_motor_reply(const gc_mit_motor_t *m, double pos_rad, double vel_rad_s,
                            double torque_nm, double temperature_c, double over_temp_c,
                            int legacy_long, uint8_t out[8]);
/* Torque the motor applies at now_us for measured (unzeroed) position and velocity. */
double gc_mit_motor_torque(gc_mit_motor_t *m, double pos_rad, double vel_rad_s, uint32_t now_us);

#ifdef __cplusplus
}
#endif
#endif
