#include "gc_knee.h"

#include <math.h>

void gc_knee_params_default(gc_knee_params_t *p) {
  p->inertia_kg_m2 = 0.15f;
  p->damping_nm_s_per_rad = 0.5f;
  p->torque_limit_nm = 40.0f;
  p->min_angle_deg = 0.0f;
  p->max_angle_deg = 120.0f;
  p->encoder_counts = 16384; /* 14-bit absolute encoder */
  p->ambient_c = 25.0f;
  p->heat_c_per_nm2_s = 0.002f;
  p->cool_time_s = 120.0f;
}

void gc_knee_init(gc_knee_t *k, const gc_knee_params_t *p, float angle_deg) {
  k->p = *p;
  k->angle_deg = angle_deg;
  k->velocity_dps = 0.0f;
  k->torque_nm = 0.0f;
  k->temperature_c = p->ambient_c;
  k->extra_heat_c = 0.0f;
}

void gc_knee_step(gc_knee_t *k, float torque_nm, float dt_s) {
  const float rad = 0.017453292519943295f;
  float lim = k->p.torque_limit_nm;
  float tau = torque_nm > lim ? lim : (torque_nm < -lim ? -lim : torque_nm);
  k->torque_nm = tau;
  int sub = (int)ceilf(dt_s / 0.0005f);
  if (sub < 1) sub = 1;
  if (sub > 200) sub = 200; /* a long pause is not simulated finer than 0.1 s */
  float h = dt_s / (float)sub;
  for (int i = 0; i < sub; ++i) {
    float w = k->velocity_dps * rad;
    float acc = (tau - k->p.damping_nm_s_per_rad * w) / k->p.inertia_kg_m2; /* rad/s^2 */
    w += acc * h; /* semi-implicit Euler: velocity first */
    k->velocity_dps = w / rad;
    k->angle_deg += k->velocity_dps * h;
    if (k->angle_deg < k->p.min_angle_deg) { /* hard stop absorbs the motion */
      k->angle_deg = k->p.min_angle_deg;
      if (k->velocity_dps < 0) k->velocity_dps = 0;
    } else if (k->angle_deg > k->p.max_angle_deg) {
      k->angle_deg = k->p.max_angle_deg;
      if (k->velocity_dps > 0) k->velocity_dps = 0;
    }
  }
  float amb = k->p.ambient_c + k->extra_heat_c;
  k->temperature_c += dt_s * (k->p.heat_c_per_nm2_s * tau * tau -
                              (k->temperature_c - amb) / k->p.cool_time_s);
}

void gc_knee_measure(const gc_knee_t *k, gc_measurement_t *m) {
  float a = k->angle_deg;
  if (k->p.encoder_counts) {
    float q = 360.0f / (float)k->p.encoder_counts;
    a = roundf(a / q) * q;
  }
  m->angle_deg = a;
  m->velocity_dps = k->velocity_dps;
  m->torque_nm = k->torque_nm;
  m->temperature_c = k->temperature_c;
}
