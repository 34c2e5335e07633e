// The emulated knee joint: motion under torque, hard limits, encoder quantisation, heating.
#include <gtest/gtest.h>

#include <cmath>

#include "gc_knee.h"

namespace {

TEST(Knee, AcceleratesUnderTorqueAndStopsAtLimits) {
  gc_knee_params_t p;
  gc_knee_params_default(&p);
  gc_knee_t k;
  gc_knee_init(&k, &p, 60.0f);
  gc_knee_step(&k, 5.0f, 0.01f);
  EXPECT_GT(k.velocity_dps, 0.0f);
  EXPECT_GT(k.angle_deg, 60.0f);
  for (int i = 0; i < 2000; ++i) gc_knee_step(&k, 40.0f, 0.001f);
  EXPECT_FLOAT_EQ(k.angle_deg, 120.0f);
  for (int i = 0; i < 2000; ++i) gc_knee_step(&k, -40.0f, 0.001f);
  EXPECT_FLOAT_EQ(k.angle_deg, 0.0f);
}

TEST(Knee, TorqueSaturatesAndHeats) {
  gc_knee_params_t p;
  gc_knee_params_default(&p);
  gc_knee_t k;
  gc_knee_init(&k, &p, 60.0f);
  gc_knee_step(&k, 1000.0f, 0.001f);
  EXPECT_FLOAT_EQ(k.torque_nm, p.torque_limit_nm);
  float t0 = k.temperature_c;
  for (int i = 0; i < 1000; ++i) gc_knee_step(&k, 30.0f, 0.001f);
  EXPECT_GT(k.temperature_c, t0);
}

TEST(Knee, EncoderQuantises) {
  gc_knee_params_t p;
  gc_knee_params_default(&p);
  gc_knee_t k;
  gc_knee_init(&k, &p, 45.01f);
  gc_measurement_t m;
  gc_knee_measure(&k, &m);
  float q = 360.0f / 16384.0f;
  EXPECT_NEAR(std::round(m.angle_deg / q) * q, m.angle_deg, 1e-4f);
  EXPECT_LE(std::fabs(m.angle_deg - 45.01f), q / 2 + 1e-5f);
}

}  // namespace
