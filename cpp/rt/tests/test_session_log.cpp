#include <gtest/gtest.h>

#include <cmath>

#include "session_log.hpp"

using namespace gaitcast::rt;

TEST(SessionLog, CellsAsPythonWritesThem) {
  EXPECT_EQ(format_cell(12.5), "12.5");
  EXPECT_EQ(format_cell(3.0), "3.0");
  EXPECT_EQ(format_cell(0.1234567), "0.123457");  // round(x, 6)
  EXPECT_EQ(format_cell(-0.0000001), "0.0");
  EXPECT_EQ(format_cell(std::nan("")), "");
  EXPECT_EQ(format_cell(0.00001), "1e-05");
}

TEST(SessionLog, TheColumnsOfGaitcastRun) {
  // python/gaitcast/online/session_log.py COLUMNS, in order.
  const std::vector<std::string> want = {
      "seq", "sample_index", "t_stream_s", "angle_deg", "pattern", "mu", "sigma", "phase_start", "phase_end", "flags",
      "compute_us", "true_deg", "t_arrival_us", "t_handover_us", "t_ready_us", "t_written_us", "t_rx_us", "t_apply_us",
      "t_reply_us", "measured_deg", "measured_vel_dps", "torque_nm", "device_state", "device_faults", "action"};
  ASSERT_EQ(kSessionColumnCount, want.size());
  for (std::size_t i = 0; i < want.size(); ++i) EXPECT_EQ(kSessionColumns[i], want[i]);
  Row r;
  r.seq = 7;
  r.angle_deg = 30.25;
  r.action = "sent";
  const std::string line = csv_line(r);
  EXPECT_EQ(line, "7,,,30.25,,,,,,,,,,,,,,,,,,,,,sent\r\n");
}
