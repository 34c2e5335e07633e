/* Emulated knee joint of the exoskeleton: inertia, viscous damping, actuator torque limit, hard
 * joint limits (0..120 deg by default), encoder quantisation and a first-order thermal model.
 * Part of the simulator, not of the firmware a board runs; C99 so it runs at 1 kHz cheaply. */
#ifndef GC_KNEE_H
#define GC_KNEE_H

#include "gc_firmware.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
  float inertia_kg_m2;       /* shank + foot + exoskeleton cuff about the knee */
  float damping_nm_s_per_rad;
  float torque_limit_nm;     /* actuator saturation */
  float min_angle_deg;
  float max_angle_deg;
  unsigned encoder_counts;   /* counts per revolution; 0 = no quantisation */
  float ambient_c;
  float heat_c_per_nm2_s;    /* winding heating per squared torque */
  float cool_time_s;         /* thermal time constant */
} gc_knee_params_t;

typedef struct {
  gc_knee_params_t p;
  float angle_deg;
  float velocity_dps;
  float torque_nm;           /* applied (after saturation) */
  float temperature_c;
  float extra_heat_c;        /* injected temperature rise */
} gc_knee_t;

void gc_knee_params_default(gc_knee_params_t *p);
void gc_knee_init(gc_knee_t *k, const gc_knee_params_t *p, float angle_deg);
/* Advance by dt seconds under the commanded torque (sub-stepped for stability). */
void gc_knee_step(gc_knee_t *k, float torque_nm, float dt_s);
/* What the board's sensors read: encoder-quantised angle, velocity, torque, temperature. */
void gc_knee_measure(const gc_knee_t *k, gc_measurement_t *m);

#ifdef __cplusplus
}
#endif
#endif
