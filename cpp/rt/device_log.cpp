#include "device_log.hpp"

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>

#include "clock.hpp"

namespace gaitcast::rt {

std::vector<TargetRecord> read_target_log(const std::string& path) {
  std::vector<TargetRecord> out;
  std::ifstream f(path);
  if (!f) return out;
  std::string line;
  std::vector<std::string> header;
  if (!std::getline(f, line)) return out;
  {
    std::istringstream is(line);
    std::string c;
    while (std::getline(is, c, ',')) {
      while (!c.empty() && (c.back() == '\r' || c.back() == ' ')) c.pop_back();
      header.push_back(c);
    }
  }
  while (std::getline(f, line)) {
    std::istringstream is(line);
    std::string c;
    TargetRecord r;
    bool ok = true;
    for (std::size_t k = 0; k < header.size(); ++k) {
      if (!std::getline(is, c, ',')) c.clear();
      while (!c.empty() && (c.back() == '\r' || c.back() == ' ')) c.pop_back();
      std::optional<std::int64_t> v;
      if (!c.empty()) {
        char* end = nullptr;
        v = std::strtoll(c.c_str(), &end, 10);
        if (*end) ok = false;  // a line cut short by a crash
      }
      if (header[k] == "seq") r.seq = v;
      else if (header[k] == "t_emg_us") r.t_emg_us = v;
      else if (header[k] == "t_rx_us") r.t_rx_us = v;
      else if (header[k] == "t_apply_us") r.t_apply_us = v;
    }
    if (ok) out.push_back(r);
  }
  return out;
}

namespace {

int fill(Row& row, const TargetRecord& rec) {
  const std::int64_t w = *row.t_written_us;
  if (!row.t_rx_us && rec.t_rx_us) row.t_rx_us = unwrap32(static_cast<std::uint32_t>(*rec.t_rx_us), w);
  if (rec.t_apply_us) row.t_apply_us = unwrap32(static_cast<std::uint32_t>(*rec.t_apply_us), w);
  return 1;
}

}  // namespace

std::int64_t merge_target_log(std::vector<Row>& rows, const std::vector<TargetRecord>& recs, bool by_seq,
                              double max_wire_ms) {
  std::vector<Row*> sent;
  for (auto& r : rows)
    if (r.t_written_us) sent.push_back(&r);
  std::stable_sort(sent.begin(), sent.end(), [](Row* a, Row* b) { return *a->t_written_us < *b->t_written_us; });
  std::int64_t matched = 0;
  if (by_seq) {
    std::map<std::pair<std::int64_t, std::int64_t>, const TargetRecord*> index;
    for (const auto& r : recs)
      if (r.seq && r.t_emg_us) index[{*r.seq, *r.t_emg_us}] = &r;
    for (Row* row : sent) {
      auto it = index.find({row->seq.value_or(-1), static_cast<std::int64_t>(row->t_emg)});
      if (it != index.end()) matched += fill(*row, *it->second);
    }
    return matched;
  }
  std::vector<const TargetRecord*> rx;
  for (const auto& r : recs)
    if (r.t_rx_us) rx.push_back(&r);
  std::size_t j = 0;
  for (Row* row : sent) {
    const std::int64_t w = *row->t_written_us;
    while (j < rx.size()) {
      const std::int64_t t = unwrap32(static_cast<std::uint32_t>(*rx[j]->t_rx_us), w);
      if (t < w) {
        ++j;
        continue;
      }
      if (t - w <= max_wire_ms * 1000) {
        matched += fill(*row, *rx[j]);
        ++j;
      }
      break;
    }
  }
  return matched;
}

}  // namespace gaitcast::rt
