// gaitcast_sim._firmware: the portable firmware core and the emulated knee, for the simulator.
// The simulator feeds bytes/frames with the receive time and calls advance(now_us), which runs
// the 1 kHz controller ticks that fell due since the last call (each: measure, tick, step plant).
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

extern "C" {
#include "gc_firmware.h"
#include "gc_knee.h"
#include "gc_mit.h"
}

namespace py = pybind11;

namespace {

constexpr uint32_t kTickUs = 1000;
constexpr int kMaxCatchUpTicks = 2000;  // after a long stall, the plant jumps instead of replaying

gc_knee_params_t knee_params(const py::dict& kw) {
  gc_knee_params_t p;
  gc_knee_params_default(&p);
  for (auto item : kw) {
    auto key = item.first.cast<std::string>();
    if (key == "inertia_kg_m2") p.inertia_kg_m2 = item.second.cast<float>();
    else if (key == "damping_nm_s_per_rad") p.damping_nm_s_per_rad = item.second.cast<float>();
    else if (key == "torque_limit_nm") p.torque_limit_nm = item.second.cast<float>();
    else if (key == "min_angle_deg") p.min_angle_deg = item.second.cast<float>();
    else if (key == "max_angle_deg") p.max_angle_deg = item.second.cast<float>();
    else if (key == "encoder_counts") p.encoder_counts = item.second.cast<unsigned>();
    else if (key == "ambient_c") p.ambient_c = item.second.cast<float>();
    else
      throw py::value_error("unknown knee parameter '" + key +
                            "': use inertia_kg_m2, damping_nm_s_per_rad, torque_limit_nm, "
                            "min_angle_deg, max_angle_deg, encoder_counts, ambient_c");
  }
  if (!(p.inertia_kg_m2 > 0) || !(p.min_angle_deg < p.max_angle_deg) || !(p.torque_limit_nm >= 0))
    throw py::value_error("knee parameters need inertia > 0, min_angle < max_angle, torque limit >= 0");
  return p;
}

// Ticks due in (last, now]: a wrap-safe walk over 1 ms boundaries.
template <class F>
void advance_ticks(uint32_t& last, uint32_t now, F&& one_tick) {
  uint32_t due = (now - last) / kTickUs;
  if (due > static_cast<uint32_t>(kMaxCatchUpTicks)) {
    last = now - kMaxCatchUpTicks * kTickUs;
    due = kMaxCatchUpTicks;
  }
  for (uint32_t i = 0; i < due; ++i) {
    last += kTickUs;
    one_tick(last);
  }
}

class UartDevice {
 public:
  UartDevice(uint32_t now_us, float start_angle_deg, const py::dict& knee) {
    gc_fw_init(&fw_, now_us);
    auto p = knee_params(knee);
    gc_knee_init(&knee_, &p, start_angle_deg);
    last_tick_ = now_us;
    tick(now_us);
  }
  py::bytes receive(const py::bytes& data, uint32_t now_us) {
    std::string s = data;
    uint8_t before = fw_.state;
    gc_fw_receive(&fw_, reinterpret_cast<const uint8_t*>(s.data()), s.size(), now_us);
    note_state(before, now_us);
    std::string out(fw_.tx_len, '\0');
    size_t n = gc_fw_take_tx(&fw_, reinterpret_cast<uint8_t*>(out.data()), out.size());
    out.resize(n);
    return py::bytes(out);
  }
  // Returns the targets applied by the ticks that ran: [(seq, t_apply_us)].
  std::vector<std::pair<uint16_t, uint32_t>> advance(uint32_t now_us) {
    std::vector<std::pair<uint16_t, uint32_t>> applied;
    advance_ticks(last_tick_, now_us, [&](uint32_t t) {
      uint8_t before = fw_.state;
      gc_apply_event_t ev = tick(t);
      if (ev.applied) applied.emplace_back(ev.seq, ev.t_apply_us);
      note_state(before, t);
    });
    return applied;
  }
  // State changes since the last call: [(device time, old, new)], stamped with the tick or the
  // receive time at which the firmware made them (not when the simulator got round to it).
  std::vector<std::tuple<uint32_t, uint8_t, uint8_t>> take_transitions() {
    auto out = std::move(transitions_);
    transitions_.clear();
    return out;
  }
  uint32_t next_tick_us() const { return last_tick_ + kTickUs; }
  py::dict counters() const {
    py::dict d;
    d["rx_ok"] = fw_.parser.frames_ok;
    d["rx_crc_errors"] = fw_.parser.crc_errors;
    d["rx_frame_errors"] = fw_.parser.frame_errors;
    d["rx_garbage_bytes"] = fw_.parser.garbage_bytes;
    d["watchdog_trips"] = fw_.watchdog_trips;
    d["targets_accepted"] = fw_.targets_accepted;
    d["nacks_sent"] = fw_.nacks_sent;
    d["tx_overflows"] = fw_.tx_overflows;
    return d;
  }
  gc_fw_t fw_;
  gc_knee_t knee_;

 private:
  gc_apply_event_t tick(uint32_t t) {
    gc_measurement_t m;
    gc_knee_measure(&knee_, &m);
    gc_apply_event_t ev;
    float torque = gc_fw_tick(&fw_, t, &m, &ev);
    gc_knee_step(&knee_, torque, kTickUs * 1e-6f);
    return ev;
  }
  void note_state(uint8_t before, uint32_t t) {
    if (fw_.state != before && transitions_.size() < 1024) transitions_.emplace_back(t, before, fw_.state);
  }
  uint32_t last_tick_;
  std::vector<std::tuple<uint32_t, uint8_t, uint8_t>> transitions_;
};

gc_mit_range_t range_from(const py::dict& d) {
  gc_mit_range_t r{};
  auto get = [&](const char* k) {
    if (!d.contains(k)) throw py::value_error(std::string("motor range lacks '") + k + "'");
    return d[k].cast<double>();
  };
  r.p_min = get("p_min"); r.p_max = get("p_max"); r.v_min = get("v_min"); r.v_max = get("v_max");
  r.t_min = get("t_min"); r.t_max = get("t_max"); r.kp_min = get("kp_min");
  r.kp_max = get("kp_max"); r.kd_min = get("kd_min"); r.kd_max = get("kd_max");
  r.pole_pairs = get("pole_pairs"); r.gear_ratio = get("gear_ratio");
  r.kt_nm_per_a = get("kt_nm_per_a");
  return r;
}

// An AK-series actuator in MIT mode driving the knee through gear_ratio and offset_rad.
class MitActuator {
 public:
  MitActuator(const std::string& profile, const py::dict& range, uint8_t motor_id,
              uint32_t timeout_us, double gear_ratio, double offset_rad, bool legacy_long,
              uint32_t now_us, float start_angle_deg, const py::dict& knee)
      : gear_(gear_ratio), offset_(offset_rad), long_(legacy_long) {
    if (profile == "legacy") profile_ = GC_MIT_LEGACY;
    else if (profile == "cubemars_v3") profile_ = GC_MIT_CUBEMARS_V3;
    else throw py::value_error("unknown CAN profile '" + profile + "': use legacy or cubemars_v3");
    if (!(std::isfinite(gear_ratio) && gear_ratio != 0.0))
      throw py::value_error("gear ratio must be finite and non-zero");
    auto r = range_from(range);
    gc_mit_motor_init(&motor_, profile_, &r, motor_id, timeout_us, now_us);
    auto p = knee_params(knee);
    gc_knee_init(&knee_, &p, start_angle_deg);
    last_tick_ = now_us;
  }
  uint32_t command_id() const { return gc_mit_cmd_id(profile_, motor_.motor_id); }
  uint32_t reply_id() const { return gc_mit_reply_id(profile_, motor_.motor_id); }
  bool extended() const { return profile_ == GC_MIT_CUBEMARS_V3; }
  // The reply to one received frame, or None when the frame is not for this motor.
  std::optional<py::bytes> receive(uint32_t arb_id, const py::bytes& data, uint32_t now_us) {
    if (arb_id != command_id()) return std::nullopt;
    std::string s = data;
    if (!gc_mit_motor_receive(&motor_, reinterpret_cast<const uint8_t*>(s.data()),
                              static_cast<unsigned>(s.size()), motor_pos(), now_us))
      return std::nullopt;
    ++commands_;
    uint8_t out[8];
    unsigned n = gc_mit_motor_reply(&motor_, motor_pos(), gear_ * knee_.velocity_dps * 0.017453292519943295,
                                    last_torque_, knee_.temperature_c, 80.0, long_, out);
    return py::bytes(reinterpret_cast<const char*>(out), n);
  }
  void advance(uint32_t now_us) {
    advance_ticks(last_tick_, now_us, [&](uint32_t t) {
      double w = gear_ * knee_.velocity_dps * 0.017453292519943295;
      last_torque_ = gc_mit_motor_torque(&motor_, motor_pos(), w, t);
      if (knee_.temperature_c > 80.0f) last_torque_ = 0.0;  // the driver cuts out when hot
      gc_knee_step(&knee_, static_cast<float>(last_torque_ * gear_), kTickUs * 1e-6f);
    });
  }
  uint32_t next_tick_us() const { return last_tick_ + kTickUs; }
  double motor_pos() const { return gear_ * knee_.angle_deg * 0.017453292519943295 + offset_; }
  gc_mit_motor_t motor_;
  gc_knee_t knee_;
  int profile_;
  double gear_, offset_;
  bool long_;
  double last_torque_ = 0.0;
  uint64_t commands_ = 0;

 private:
  uint32_t last_tick_;
};

}  // namespace

PYBIND11_MODULE(_firmware, m) {
  m.doc() = "gaitcast firmware core (C99) with the emulated knee joint, for the simulator";
  m.attr("TICK_US") = kTickUs;
  py::class_<UartDevice>(m, "UartDevice")
      .def(py::init<uint32_t, float, const py::dict&>(), py::arg("now_us"),
           py::arg("start_angle_deg") = 10.0f, py::arg("knee") = py::dict())
      .def("receive", &UartDevice::receive, py::arg("data"), py::arg("now_us"),
           "Handle received bytes at now_us; returns the reply bytes")
      .def("advance", &UartDevice::advance, py::arg("now_us"))
      .def("take_transitions", &UartDevice::take_transitions)
      .def_property_readonly("next_tick_us", &UartDevice::next_tick_us)
      .def_property_readonly("counters", &UartDevice::counters)
      .def_property_readonly("state", [](const UartDevice& d) { return d.fw_.state; })
      .def_property_readonly("faults", [](const UartDevice& d) { return d.fw_.faults; })
      .def_property_readonly("setpoint_deg", [](const UartDevice& d) { return d.fw_.setpoint_deg; })
      .def_property_readonly("watchdog_ms", [](const UartDevice& d) { return d.fw_.config.watchdog_ms; })
      .def_property_readonly("config", [](const UartDevice& d) {
        py::dict c;
        c["watchdog_ms"] = d.fw_.config.watchdog_ms;
        c["min_angle_deg"] = d.fw_.config.min_angle_cdeg / 100.0;
        c["max_angle_deg"] = d.fw_.config.max_angle_cdeg / 100.0;
        c["max_rate_dps"] = d.fw_.config.max_rate_cdps / 100.0;
        return c;
      })
      .def_property_readonly("target_deg", [](const UartDevice& d) { return d.fw_.target_deg; })
      .def_property_readonly("sensor_faults", [](const UartDevice& d) { return d.fw_.sensor_faults; })
      .def_property_readonly("angle_deg", [](const UartDevice& d) { return d.knee_.angle_deg; })
      .def_property_readonly("velocity_dps", [](const UartDevice& d) { return d.knee_.velocity_dps; })
      .def_property_readonly("torque_nm", [](const UartDevice& d) { return d.knee_.torque_nm; })
      .def_property("temperature_c", [](const UartDevice& d) { return d.knee_.temperature_c; },
                    [](UartDevice& d, float t) { d.knee_.temperature_c = t; });
  py::class_<MitActuator>(m, "MitActuator")
      .def(py::init<const std::string&, const py::dict&, uint8_t, uint32_t, double, double, bool,
                    uint32_t, float, const py::dict&>(),
           py::arg("profile"), py::arg("range"), py::arg("motor_id"), py::arg("timeout_us"),
           py::arg("gear_ratio"), py::arg("offset_rad"), py::arg("legacy_long"), py::arg("now_us"),
           py::arg("start_angle_deg") = 10.0f, py::arg("knee") = py::dict())
      .def("receive", &MitActuator::receive, py::arg("arbitration_id"), py::arg("data"),
           py::arg("now_us"))
      .def("advance", &MitActuator::advance, py::arg("now_us"))
      .def_property_readonly("next_tick_us", &MitActuator::next_tick_us)
      .def_property_readonly("command_id", &MitActuator::command_id)
      .def_property_readonly("reply_id", &MitActuator::reply_id)
      .def_property_readonly("extended", &MitActuator::extended)
      .def_property_readonly("motor_mode", [](const MitActuator& a) { return a.motor_.motor_mode; })
      .def_property_readonly("timeouts", [](const MitActuator& a) { return a.motor_.timeouts; })
      .def_property_readonly("timed_out", [](const MitActuator& a) { return a.motor_.timed_out; })
      .def_property_readonly("timed_out_at_us", [](const MitActuator& a) { return a.motor_.timed_out_at_us; })
      .def_property_readonly("last_cmd_us", [](const MitActuator& a) { return a.motor_.last_cmd_us; })
      .def_property_readonly("timeout_us", [](const MitActuator& a) { return a.motor_.timeout_us; })
      .def_property_readonly("encoder_fault", [](const MitActuator& a) { return a.motor_.encoder_fault; })
      .def_property_readonly("commands", [](const MitActuator& a) { return a.commands_; })
      .def_property_readonly("angle_deg", [](const MitActuator& a) { return a.knee_.angle_deg; })
      .def_property_readonly("velocity_dps", [](const MitActuator& a) { return a.knee_.velocity_dps; })
      .def_property_readonly("torque_nm", [](const MitActuator& a) { return a.last_torque_; })
      .def_property("temperature_c", [](const MitActuator& a) { return a.knee_.temperature_c; },
                    [](MitActuator& a, float t) { a.knee_.temperature_c = t; });
}
