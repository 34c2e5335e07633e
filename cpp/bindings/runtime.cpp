// Python face of the runtime: gaitcast._core.runtime (wrapped by gaitcast.runtime).
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "array_checks.hpp"
#include "gaitcast/bundle.hpp"
#include "gaitcast/fixed_period_loop.hpp"
#include "gaitcast/mask_slice.hpp"
#include "gaitcast/runtime.hpp"
#include "gaitcast/sha256.hpp"

namespace py = pybind11;
using namespace gaitcast;

namespace {
// One prediction as a flat record: the numpy structured dtype of Runtime.process's result.
struct PredictionRow {
  std::int64_t sample_index;
  float angle_deg, raw_angle_deg, pattern, mu, sigma, phase_start, phase_end;
  std::uint32_t flags;
  std::int64_t filter_ns, timing_ns, masking_ns, model_ns, safety_ns, total_ns, cpu_ns;
};

PredictionRow to_row(const Prediction& p) {
  return {p.sample_index, p.angle_deg, p.raw_angle_deg, p.pattern, p.mu, p.sigma, p.phase_start, p.phase_end,
          p.flags, p.times.filter_ns, p.times.timing_ns, p.times.masking_ns, p.times.model_ns, p.times.safety_ns,
          p.times.total_ns, p.times.cpu_ns};
}

py::dict hist_dict(const LatencyHistogram& h) {
  py::dict d;
  d["count"] = h.count();
  d["p50_ns"] = h.percentile_ns(0.5);
  d["p99_ns"] = h.percentile_ns(0.99);
  d["p999_ns"] = h.percentile_ns(0.999);
  d["max_ns"] = h.max_ns();
  d["mean_ns"] = h.mean_ns();
  return d;
}

py::dict stage_dict(const StageHistograms& s) {
  py::dict d;
  d["filter"] = hist_dict(s.filter);
  d["timing"] = hist_dict(s.timing);
  d["masking"] = hist_dict(s.masking);
  d["model"] = hist_dict(s.model);
  d["safety"] = hist_dict(s.safety);
  d["total"] = hist_dict(s.total);
  d["cpu"] = hist_dict(s.cpu);
  return d;
}

py::array window_array(const float* p, int C, int L) {
  py::array_t<float> a({C, L});
  std::copy(p, p + static_cast<std::size_t>(C) * L, a.mutable_data());
  return a;
}

// The loop, the queue it reads and the sink it writes to, kept together for Python.
struct PyLoop {
  std::unique_ptr<SampleQueue> queue;
  std::unique_ptr<FixedPeriodLoop> loop;
  // Time the loop's thread waited for the GIL before each sink call; written and read with the
  // GIL held.
  std::shared_ptr<LatencyHistogram> gil_wait = std::make_shared<LatencyHistogram>();
  // Destroyed with the GIL held: the loop thread may be waiting for it inside the sink, so stop it
  // with the GIL released, then drop the sink (a Python object) with the GIL held again.
  ~PyLoop() {
    if (loop) {
      py::gil_scoped_release release;
      loop->stop();
    }
    loop.reset();
  }
};

py::dict loop_stats_dict(const LoopStats& s) {
  py::dict d;
  d["realtime"] = s.realtime;
  d["realtime_note"] = s.realtime_note;
  d["policy_priority"] = s.policy_priority;
  d["cpu"] = s.cpu;
  d["cpu_note"] = s.cpu_note;
  d["data_wakeups"] = s.data_wakeups;
  d["late_data"] = s.late_data;
  d["memory_locked"] = s.memory_locked;
  d["memory_note"] = s.memory_note;
  d["cycles"] = s.cycles;
  d["overruns"] = s.overruns;
  d["missed_cycles"] = s.missed_cycles;
  d["predictions"] = s.predictions;
  d["samples"] = s.samples;
  d["stages"] = stage_dict(s.stages);
  d["output"] = hist_dict(s.output);
  d["cycle"] = hist_dict(s.cycle);
  d["wake_late"] = hist_dict(s.wake_late);
  return d;
}
}  // namespace

void bind_runtime(py::module_& m) {
  // C++ BundleError surfaces as gaitcast.errors.BundleError (a GaitcastError: the CLI prints it).
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const BundleError& e) {
      py::object cls = py::module_::import("gaitcast.errors").attr("BundleError");
      PyErr_SetString(cls.ptr(), e.what());
    }
  });
  PYBIND11_NUMPY_DTYPE(PredictionRow, sample_index, angle_deg, raw_angle_deg, pattern, mu, sigma, phase_start,
                       phase_end, flags, filter_ns, timing_ns, masking_ns, model_ns, safety_ns, total_ns, cpu_ns);
  m.attr("prediction_dtype") = py::dtype::of<PredictionRow>();
  m.attr("SCHEMA_VERSION") = kBundleSchemaVersion;
  py::dict fl;
  fl["CLAMPED"] = flags::kClamped;
  fl["RATE_LIMITED"] = flags::kRateLimited;
  fl["NONFINITE_OUTPUT"] = flags::kNonFiniteOutput;
  fl["HELD"] = flags::kHeld;
  fl["NONFINITE_INPUT"] = flags::kNonFiniteInput;
  fl["FLAT"] = flags::kFlat;
  fl["SATURATED"] = flags::kSaturated;
  fl["GAP"] = flags::kGap;
  m.attr("FLAGS") = fl;

  m.def("sha256_file", &sha256_file_hex, py::arg("path"));
  m.def("check_bundle", [](const std::string& dir) { load_bundle(dir); }, py::arg("dir"),
        "Read and check a bundle exactly as the runtime does (raises BundleError)");
  m.def(
      "mask_slice",
      [](py::array_t<double, py::array::c_style | py::array::forcecast> mask, double ps, double pe, int length) {
        if (mask.ndim() != 2) throw py::value_error("mask_slice: mask must have shape (bins, channels)");
        if (length < 1) throw py::value_error("mask_slice: length must be >= 1");
        const int bins = static_cast<int>(mask.shape(0)), C = static_cast<int>(mask.shape(1));
        ActivationMask am(std::vector<double>(mask.data(), mask.data() + mask.size()), bins, C);
        std::vector<float> cl(static_cast<std::size_t>(C) * length);
        am.slice_channels_first(ps, pe, length, cl.data());
        py::array_t<float> out({length, C});
        auto o = out.mutable_unchecked<2>();
        for (int i = 0; i < length; ++i)
          for (int c = 0; c < C; ++c) o(i, c) = cl[static_cast<std::size_t>(c) * length + i];
        return out;
      },
      py::arg("mask"), py::arg("phase_start"), py::arg("phase_end"), py::arg("length"),
      "The runtime's mask slice, (length, channels) float32 (the contract of gaitcast.data.masks.mask_slice)");
  m.def(
      "activation_filter",
      [](py::array_t<float, py::array::c_style | py::array::forcecast> x,
         py::array_t<float, py::array::c_style | py::array::forcecast> s) {
        if (x.ndim() != 2 || s.ndim() != 2 || x.shape(0) != s.shape(0) || x.shape(1) != s.shape(1))
          throw py::value_error("activation_filter: window and slice must both be (C, L) of the same shape");
        py::array_t<float> out({x.shape(0), x.shape(1)});
        activation_filter(x.data(), s.data(), static_cast<std::size_t>(x.size()), out.mutable_data());
        return out;
      },
      py::arg("window"), py::arg("slice"), "x * m / (sqrt(mean(m**2)) + 1e-6) on (C, L) float32");

  // Batched forms for training: every window its own subject mask and phases, the runtime's own
  // per-window code (train/serve parity by construction), GIL released.
  m.def(
      "mask_slices",
      [](py::array_t<double, py::array::c_style | py::array::forcecast> masks,
         py::array_t<std::int64_t, py::array::c_style | py::array::forcecast> subject,
         py::array_t<double, py::array::c_style | py::array::forcecast> ps,
         py::array_t<double, py::array::c_style | py::array::forcecast> pe, int length) {
        if (masks.ndim() != 3) throw py::value_error("mask_slices: masks must have shape (subjects, bins, channels)");
        if (subject.ndim() != 1 || ps.ndim() != 1 || pe.ndim() != 1 || ps.shape(0) != subject.shape(0) ||
            pe.shape(0) != subject.shape(0))
          throw py::value_error("mask_slices: subject, phase_start and phase_end must be 1-D of one length");
        if (length < 1) throw py::value_error("mask_slices: length must be >= 1");
        const py::ssize_t S = masks.shape(0), B = subject.shape(0);
        const int bins = static_cast<int>(masks.shape(1)), C = static_cast<int>(masks.shape(2));
        std::vector<ActivationMask> am;
        am.reserve(static_cast<std::size_t>(S));
        const std::size_t per = static_cast<std::size_t>(bins) * C;
        for (py::ssize_t k = 0; k < S; ++k)
          am.emplace_back(std::vector<double>(masks.data() + k * per, masks.data() + (k + 1) * per), bins, C);
        const std::int64_t* sj = subject.data();
        for (py::ssize_t b = 0; b < B; ++b)
          if (sj[b] < 0 || sj[b] >= S)
            throw py::value_error("mask_slices: subject index " + std::to_string(sj[b]) + " outside 0.." +
                                  std::to_string(S - 1));
        py::array_t<float> out({B, static_cast<py::ssize_t>(C), static_cast<py::ssize_t>(length)});
        float* o = out.mutable_data();
        const double *a = ps.data(), *e = pe.data();
        {
          py::gil_scoped_release nogil;
          for (py::ssize_t b = 0; b < B; ++b)
            am[static_cast<std::size_t>(sj[b])].slice_channels_first(a[b], e[b], length,
                                                                     o + b * static_cast<py::ssize_t>(C) * length);
        }
        return out;
      },
      py::arg("masks"), py::arg("subject"), py::arg("phase_start"), py::arg("phase_end"), py::arg("length"),
      "mask_slice for a batch: (B, channels, length) float32, channels first");
  m.def(
      "activation_filter_batch",
      [](py::array_t<float, py::array::c_style | py::array::forcecast> x,
         py::array_t<float, py::array::c_style | py::array::forcecast> s) {
        if (x.ndim() != 3 || s.ndim() != 3 || x.shape(0) != s.shape(0) || x.shape(1) != s.shape(1) ||
            x.shape(2) != s.shape(2))
          throw py::value_error("activation_filter_batch: windows and slices must both be (B, C, L) of one shape");
        py::array_t<float> out({x.shape(0), x.shape(1), x.shape(2)});
        const std::size_t n = static_cast<std::size_t>(x.shape(1) * x.shape(2));
        const float *xp = x.data(), *sp = s.data();
        float* op = out.mutable_data();
        {
          py::gil_scoped_release nogil;
          for (py::ssize_t b = 0; b < x.shape(0); ++b)
            activation_filter(xp + b * n, sp + b * n, n, op + b * n);
        }
        return out;
      },
      py::arg("windows"), py::arg("slices"), "activation_filter per window of (B, C, L) float32");

  py::class_<Runtime, std::shared_ptr<Runtime>>(m, "Runtime")
      .def(py::init([](const std::string& dir, const std::string& lib) {
             Bundle b = load_bundle(dir);
             return std::make_shared<Runtime>(std::move(b), ort::Library::load(lib));
           }),
           py::arg("bundle_dir"), py::arg("library") = "")
      .def_property_readonly("channels", &Runtime::channels)
      .def_property_readonly("window_length", &Runtime::window_length)
      .def_property_readonly("stride", &Runtime::stride)
      .def_property_readonly("fs_hz", [](const Runtime& r) { return r.bundle().fs_hz; })
      .def_property_readonly("samples_seen", &Runtime::samples_seen)
      .def(
          "process",
          [](Runtime& r, const py::array& block, std::optional<std::uint64_t> first_counter,
             std::optional<double> first_time_s) {
            gaitcast::py_checks::require_2d(block, r.channels(), "Runtime.process");
            if (!gaitcast::py_checks::is_f32(block))
              throw py::type_error("Runtime.process: expected raw samples as float32, got " +
                                   std::string(py::str(block.dtype())) + " (use block.astype(np.float32))");
            auto in = py::array_t<float, py::array::c_style>::ensure(block);
            const std::size_t n = static_cast<std::size_t>(in.shape(0));
            std::vector<Prediction> preds;
            preds.reserve(r.max_predictions(n));
            BlockMeta meta;
            std::uint64_t counter = first_counter.value_or(0);
            double t = first_time_s.value_or(0.0);
            if (first_counter) meta.first_counter = &counter;
            if (first_time_s) meta.first_time_s = &t;
            {
              py::gil_scoped_release release;
              r.process(in.data(), n, preds, meta);
            }
            py::array_t<PredictionRow> out(static_cast<py::ssize_t>(preds.size()));
            auto* o = out.mutable_data();
            for (std::size_t i = 0; i < preds.size(); ++i) o[i] = to_row(preds[i]);
            return out;
          },
          py::arg("block"), py::arg("first_counter") = py::none(), py::arg("first_time_s") = py::none())
      .def("reset", &Runtime::reset)
      .def("seed_safety", &Runtime::seed_safety, py::arg("angle_deg"),
           "Rate-limit the next safe angle from this measured joint angle (thread-safe)")
      .def("reset_histograms", &Runtime::reset_histograms)
      .def("histograms", [](const Runtime& r) { return stage_dict(r.histograms()); })
      .def("counters",
           [](const Runtime& r) {
             const auto& c = r.counters();
             const auto& q = r.quality().counts();
             py::dict d;
             d["samples"] = c.samples;
             d["predictions"] = c.predictions;
             d["held"] = c.held;
             d["clamped"] = c.clamped;
             d["rate_limited"] = c.rate_limited;
             d["nonfinite_outputs"] = c.nonfinite_outputs;
             d["nonfinite_samples"] = q.nonfinite_samples;
             d["flat_events"] = q.flat_events;
             d["saturated_samples"] = q.saturated_samples;
             d["gaps"] = q.gaps;
             d["missing_samples"] = q.missing_samples;
             d["channel_bad_samples"] = r.quality().channel_bad_counts();
             return d;
           })
      .def("last_window", [](const Runtime& r) { return window_array(r.last_window(), r.channels(), r.window_length()); })
      .def("last_model_input",
           [](const Runtime& r) { return window_array(r.last_model_input(), r.channels(), r.window_length()); });

  py::class_<PyLoop>(m, "Loop", "Fixed-period loop on its own thread, fed through a sample queue")
      .def(py::init([](std::shared_ptr<Runtime> rt, std::size_t queue_samples, py::object sink, double period_s,
                       int realtime_priority, bool lock_memory, bool wake_on_data, int cpu,
                       double watchdog_margin_s) {
             if (!(period_s > 0)) throw py::value_error("Loop: period_s must be > 0");
             auto pl = std::make_unique<PyLoop>();
             pl->queue = std::make_unique<SampleQueue>(rt->channels(), queue_samples);
             LoopConfig cfg;
             cfg.period = std::chrono::nanoseconds(static_cast<std::int64_t>(period_s * 1e9));
             cfg.realtime_priority = realtime_priority;
             cfg.lock_memory = lock_memory;
             cfg.wake_on_data = wake_on_data;
             cfg.cpu = cpu;
             if (!(watchdog_margin_s >= 0)) throw py::value_error("Loop: watchdog_margin_s must be >= 0");
             cfg.watchdog_margin = std::chrono::nanoseconds(static_cast<std::int64_t>(watchdog_margin_s * 1e9));
             FixedPeriodLoop::Sink s;
             if (!sink.is_none()) {
               // The sink runs on the loop's thread: take the GIL only for the Python call.
               s = [sink, hist = pl->gil_wait](const Prediction& p) {
                 const auto t0 = std::chrono::steady_clock::now();
                 py::gil_scoped_acquire gil;
                 hist->record(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                  std::chrono::steady_clock::now() - t0).count());
                 py::array_t<PredictionRow> a(1);
                 a.mutable_data()[0] = to_row(p);
                 sink(a[py::int_(0)]);
               };
             }
             pl->loop = std::make_unique<FixedPeriodLoop>(*rt, *pl->queue, std::move(s), cfg);
             return pl;
           }),
           py::arg("runtime"), py::arg("queue_samples"), py::arg("sink") = py::none(), py::arg("period_s") = 0.05,
           py::arg("realtime_priority") = 80, py::arg("lock_memory") = false, py::arg("wake_on_data") = false,
           py::arg("cpu") = -1, py::arg("watchdog_margin_s") = 0.005, py::keep_alive<1, 2>())
      .def("push",
           [](PyLoop& l, const py::array& block) {
             gaitcast::py_checks::require_2d(block, l.queue->channels(), "Loop.push");
             auto in = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(block);
             return l.queue->push(in.data(), static_cast<std::size_t>(in.shape(0)));
           },
           py::arg("block"), "Queue raw samples; returns how many fitted (the rest are dropped and counted)")
      .def("start", [](PyLoop& l) { l.loop->start(); })
      .def("stop", [](PyLoop& l) {
        py::gil_scoped_release release;  // the loop thread may be waiting for the GIL in the sink
        l.loop->stop();
      })
      .def("run", [](PyLoop& l, std::uint64_t cycles) {
        py::gil_scoped_release release;
        l.loop->run(cycles);
      }, py::arg("cycles"))
      .def_property_readonly("running", [](const PyLoop& l) { return l.loop->running(); })
      .def_property_readonly("dropped", [](const PyLoop& l) { return l.queue->dropped(); })
      .def("stats", [](const PyLoop& l) {
        LoopStats st;
        {
          py::gil_scoped_release release;  // never wait for the loop's lock while holding the GIL
          st = l.loop->stats();
        }
        py::dict d = loop_stats_dict(st);
        d["gil_wait"] = hist_dict(*l.gil_wait);
        return d;
      });
}
