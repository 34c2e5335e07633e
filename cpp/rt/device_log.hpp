// The simulator's per-target log (`gaitcast-sim ... --target-log CSV`: seq, t_emg_us, t_rx_us,
// t_apply_us) merged into the session's rows, as python/gaitcast/online/device_log.py: UART rows
// match exactly by (seq, t_emg_us); CAN rows (MIT mode carries neither) in time order, each to the
// first unused record received after the frame was written and within 20 ms.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "session_log.hpp"

namespace gaitcast::rt {

struct TargetRecord {
  std::optional<std::int64_t> seq, t_emg_us, t_rx_us, t_apply_us;
};

std::vector<TargetRecord> read_target_log(const std::string& path);
// Fills t_rx_us (where missing) and t_apply_us of sent rows; returns the number matched.
std::int64_t merge_target_log(std::vector<Row>& rows, const std::vector<TargetRecord>& recs, bool by_seq,
                              double max_wire_ms = 20.0);

}  // namespace gaitcast::rt
