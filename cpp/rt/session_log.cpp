#include "session_log.hpp"

#include <charconv>
#include <cmath>
#include <fstream>
#include <stdexcept>
#include <sys/stat.h>
#include <cerrno>
#include <cstring>

#include "clock.hpp"

namespace gaitcast::rt {

const char* const kSessionColumns[] = {
    "seq", "sample_index", "t_stream_s", "angle_deg", "pattern", "mu", "sigma", "phase_start", "phase_end", "flags",
    "compute_us", "true_deg", "t_arrival_us", "t_handover_us", "t_ready_us", "t_written_us", "t_rx_us", "t_apply_us",
    "t_reply_us", "measured_deg", "measured_vel_dps", "torque_nm", "device_state", "device_faults", "action"};
const std::size_t kSessionColumnCount = sizeof(kSessionColumns) / sizeof(kSessionColumns[0]);

namespace {

std::string cell(const std::optional<double>& v) { return v ? format_cell(*v) : std::string(); }
std::string cell(const std::optional<std::int64_t>& v) { return v ? std::to_string(*v) : std::string(); }

void mkdirs(const std::string& path) {
  std::string cur;
  for (std::size_t i = 0; i <= path.size(); ++i) {
    if (i == path.size() || path[i] == '/') {
      if (!cur.empty() && ::mkdir(cur.c_str(), 0777) != 0 && errno != EEXIST)
        throw std::runtime_error("cannot create the session log folder " + path + ": " + std::strerror(errno) +
                                 "; pass a writable --log DIR");
    }
    if (i < path.size()) cur += path[i];
  }
}

}  // namespace

std::string format_cell(double v) {
  if (!std::isfinite(v)) return "";
  double r = std::round(v * 1e6) / 1e6;  // round(x, 6)
  if (r == 0) r = 0.0;                    // no "-0.0"
  char buf[64];
  auto res = std::to_chars(buf, buf + sizeof buf, r);
  std::string s(buf, res.ptr);
  if (s.find_first_of(".e") == std::string::npos) s += ".0";  // a float, as Python writes it
  return s;
}

std::string csv_line(const Row& r) {
  const std::string cells[] = {cell(r.seq), cell(r.sample_index), cell(r.t_stream_s), cell(r.angle_deg),
                               cell(r.pattern), cell(r.mu), cell(r.sigma), cell(r.phase_start), cell(r.phase_end),
                               cell(r.flags), cell(r.compute_us), cell(r.true_deg), cell(r.t_arrival_us),
                               cell(r.t_handover_us), cell(r.t_ready_us), cell(r.t_written_us), cell(r.t_rx_us),
                               cell(r.t_apply_us), cell(r.t_reply_us), cell(r.measured_deg), cell(r.measured_vel_dps),
                               cell(r.torque_nm), cell(r.device_state), cell(r.device_faults), r.action};
  std::string out;
  for (std::size_t i = 0; i < kSessionColumnCount; ++i) out += (i ? "," : "") + cells[i];
  return out + "\r\n";  // Python's csv module ends rows with CRLF
}

static std::string header_line() {
  std::string h;
  for (std::size_t i = 0; i < kSessionColumnCount; ++i) h += (i ? "," : "") + std::string(kSessionColumns[i]);
  return h + "\r\n";
}

SessionLogWriter::SessionLogWriter(const std::string& folder, nlohmann::json m) : folder_(folder) {
  mkdirs(folder);
  meta = {{"format", "gaitcast-session/1"}};
  for (auto& [k, v] : m.items()) meta[k] = v;
  meta["events"] = nlohmann::json::array();
  meta["summary"] = nullptr;
  fh_ = std::fopen((folder + "/session.csv").c_str(), "w");
  if (!fh_) throw std::runtime_error("cannot write " + folder + "/session.csv: " + std::strerror(errno));
  std::fputs(header_line().c_str(), fh_);
  last_flush_us_ = now_us();
  write_meta();
}

SessionLogWriter::~SessionLogWriter() {
  if (fh_) std::fclose(fh_);
}

void SessionLogWriter::row(const Row& r) {
  if (!fh_) return;
  std::fputs(csv_line(r).c_str(), fh_);
  const std::int64_t now = now_us();
  if (now - last_flush_us_ >= 1000000) {
    std::fflush(fh_);
    last_flush_us_ = now;
  }
}

void SessionLogWriter::event(const std::string& kind, std::int64_t t_us, nlohmann::json detail) {
  nlohmann::json e = {{"kind", kind}, {"t_us", t_us}};
  for (auto& [k, v] : detail.items()) e[k] = v;
  meta["events"].push_back(std::move(e));
}

void SessionLogWriter::rewrite(const std::vector<Row>& rows) {
  if (fh_) std::fclose(fh_);
  const std::string tmp = folder_ + "/session.csv.tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "w");
  if (!f) throw std::runtime_error("cannot write " + tmp);
  std::fputs(header_line().c_str(), f);
  for (const auto& r : rows) std::fputs(csv_line(r).c_str(), f);
  std::fclose(f);
  std::rename(tmp.c_str(), (folder_ + "/session.csv").c_str());
  fh_ = std::fopen((folder_ + "/session.csv").c_str(), "a");
}

void SessionLogWriter::flush() {
  if (closed_) return;
  if (fh_) std::fflush(fh_);
  write_meta();
}

void SessionLogWriter::close(const nlohmann::json& summary) {
  if (closed_) return;
  meta["summary"] = summary;
  if (fh_) {
    std::fclose(fh_);
    fh_ = nullptr;
  }
  write_meta();
  closed_ = true;
}

void SessionLogWriter::write_meta() {
  const std::string tmp = folder_ + "/session.json.tmp";
  {
    std::ofstream o(tmp);
    o << meta.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) << "\n";
  }
  std::rename(tmp.c_str(), (folder_ + "/session.json").c_str());
}

}  // namespace gaitcast::rt
