// The Python module strapcal._strapcal: thin bindings of the library (docs/python.md).
// It only converts: numpy arrays to Recording views (no copy for C-contiguous
// float64), keyword arguments to settings (settings.hpp: the CLI's names and
// messages), library exceptions to the strapcal.Error hierarchy. The work is
// the library's; the GIL is released while it runs.
#include <fmt/format.h>
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "strapcal/allan.hpp"
#include "strapcal/batch.hpp"
#include "strapcal/calibrate.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/compare.hpp"
#include "strapcal/error.hpp"
#include "strapcal/mean_covariance.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/session.hpp"
#include "strapcal/settings.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/static_detector.hpp"
#include "strapcal/thermal.hpp"

namespace py = pybind11;
using namespace strapcal;

namespace {

PyObject* g_error = nullptr;        // strapcal.Error
PyObject* g_usage_error = nullptr;  // strapcal.UsageError(Error)

void Raise(PyObject* type, const Error& e) {
  py::object exc = py::reinterpret_borrow<py::object>(type)(e.what());
  exc.attr("exit_code") = static_cast<int>(e.code());
  exc.attr("file") = e.file();
  exc.attr("line") = e.line();
  exc.attr("column") = e.column();
  PyErr_SetObject(type, exc.ptr());
}

// Keeps a Python object alive from C++; the last owner may be a thread without the GIL.
std::shared_ptr<const void> Keep(py::object o) {
  auto* p = new py::object(std::move(o));
  return std::shared_ptr<const void>(p, [](const void* q) {
    py::gil_scoped_acquire gil;
    delete static_cast<const py::object*>(q);
  });
}

using CArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// A C-contiguous float64 array of `h`: the same object when it is one, else one copy.
CArray AsCArray(py::handle h, const std::string& name) {
  if (h.is_none()) throw UsageError(fmt::format("{}: expected an array, got None", name));
  CArray a = CArray::ensure(h);
  if (!a) {
    PyErr_Clear();
    throw UsageError(fmt::format("{}: expected an array of numbers, got {}", name,
                                 py::str(py::type::handle_of(h).attr("__name__")).cast<std::string>()));
  }
  return a;
}

CArray AsTriad(py::handle h, const std::string& name, std::size_t n) {
  CArray a = AsCArray(h, name);
  if (a.ndim() != 2 || a.shape(1) != 3 || static_cast<std::size_t>(a.shape(0)) != n)
    throw UsageError(fmt::format("{}: expected shape ({}, 3) (samples x axes x, y, z), got {}", name, n,
                                 py::str(py::tuple(py::cast(std::vector<py::ssize_t>(a.shape(), a.shape() + a.ndim())))).cast<std::string>()));
  return a;
}

// A Recording viewing the arrays t (n,), gyro (n, 3), accel (n, 3); checked.
std::shared_ptr<Recording> RecordingOfArrays(py::handle t, py::handle gyro, py::handle accel, const std::string& source) {
  CArray ta = AsCArray(t, "t");
  if (ta.ndim() != 1) throw UsageError(fmt::format("t: expected a 1-D array of times (s), got {} dimensions", ta.ndim()));
  const std::size_t n = static_cast<std::size_t>(ta.shape(0));
  CArray g = AsTriad(gyro, "gyro", n), a = AsTriad(accel, "accel", n);
  py::tuple owners = py::make_tuple(ta, g, a);
  auto r = std::make_shared<Recording>(ViewRecording(ta.data(), g.data(), a.data(), n, Keep(owners), source));
  CheckRecording(*r);
  return r;
}

// Read-only numpy views of a recording's columns, kept alive by `owner`.
py::array ColumnArray(const double* data, std::size_t n, std::size_t cols, py::handle owner) {
  std::vector<py::ssize_t> shape = {static_cast<py::ssize_t>(n)};
  if (cols > 1) shape.push_back(static_cast<py::ssize_t>(cols));
  py::array a(py::dtype::of<double>(), shape, {}, data ? data : nullptr, owner);
  a.attr("flags").attr("writeable") = false;
  return a;
}

std::string JsonOf(const py::object& o) {
  if (o.is_none()) return "{}";
  return py::module_::import("json").attr("dumps")(o).cast<std::string>();
}

// Splits keyword arguments into reader settings and the rest.
void SplitReader(const py::kwargs& kw, py::dict* reader, py::dict* rest) {
  const auto names = ReaderSettingNames();
  for (auto item : kw) {
    const std::string k = py::str(item.first);
    if (std::find(names.begin(), names.end(), k) != names.end()) (*reader)[item.first] = item.second;
    else (*rest)[item.first] = item.second;
  }
}

// The reader keywords of a call (format, columns, rate, ...) laid over what
// each input would be read with; none given: each input's own reader.
ReaderOverride ReaderOverrideOf(const py::dict& reader) {
  const std::string reader_json = JsonOf(reader);
  if (reader_json == "{}") return {};
  return [reader_json](const ReaderOptions& base) {
    ReaderOptions x = base;
    ApplyReaderSettings(reader_json, "", &x);
    return x;
  };
}

Prior PriorOf(const py::object& p) {
  if (p.is_none()) return {};
  if (py::isinstance<py::str>(p) || py::hasattr(p, "__fspath__")) return LoadPrior(py::str(p).cast<std::string>());
  return PriorFromJsonText(JsonOf(p), "prior");
}

std::string PathOf(const py::handle& h) {
  return py::str(py::module_::import("os").attr("fspath")(h)).cast<std::string>();
}
bool IsPath(const py::handle& h) { return py::isinstance<py::str>(h) || py::hasattr(h, "__fspath__"); }

std::vector<std::string> PathsOf(const py::handle& h) {
  if (IsPath(h)) return {PathOf(h)};
  std::vector<std::string> v;
  for (auto x : h) v.push_back(PathOf(x));
  return v;
}

py::array Vec(const Eigen::Vector3d& v) {
  py::array_t<double> a(3);
  for (int i = 0; i < 3; ++i) a.mutable_at(i) = v(i);
  return a;
}
py::array Mat(const Eigen::Matrix3d& m) {
  py::array_t<double> a({3, 3});
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) a.mutable_at(i, j) = m(i, j);
  return a;
}

py::object TriadDict(const std::optional<TriadCalibration>& c) {
  if (!c) return py::none();
  py::dict d;
  d["sensor"] = ToString(c->sensor);
  d["model"] = c->model;
  d["status"] = ToString(c->status);
  d["message"] = c->message;
  d["scale_factor"] = Vec(c->scale_factor);
  d["scale_factor_sd"] = Vec(c->scale_factor_sd);
  d["bias"] = Vec(c->bias);
  d["bias_sd"] = Vec(c->bias_sd);
  d["misalignment"] = c->misalignment ? py::object(Mat(*c->misalignment)) : py::object(py::none());
  d["misalignment_sd"] = c->misalignment_sd ? py::object(Mat(*c->misalignment_sd)) : py::object(py::none());
  d["second_order"] = c->second_order ? py::object(Vec(*c->second_order)) : py::object(py::none());
  d["g_sensitivity"] = c->g_sensitivity ? py::object(Mat(*c->g_sensitivity)) : py::object(py::none());
  d["g_sensitivity_sd"] = c->g_sensitivity_sd ? py::object(Mat(*c->g_sensitivity_sd)) : py::object(py::none());
  d["iterations"] = c->iterations;
  d["termination"] = c->termination;
  d["chi2"] = c->chi2;
  d["dof"] = c->dof;
  d["chi2_p_value"] = c->chi2_p_value;
  d["model_rejected"] = c->model_rejected;
  d["condition_number"] = c->condition_number;
  d["warnings"] = c->warnings;
  return d;
}

py::object TraceDict(const std::optional<TriadCalibration>& c) {
  if (!c) return py::none();
  const std::size_t k = c->trace.size();
  py::array_t<double> lam({k, std::size_t{3}}), mu({k, std::size_t{3}}), rms(k);
  for (std::size_t i = 0; i < k; ++i) {
    for (int a = 0; a < 3; ++a) {
      lam.mutable_at(i, a) = c->trace[i].lambda(a);
      mu.mutable_at(i, a) = c->trace[i].mu(a);
    }
    rms.mutable_at(i) = c->trace[i].rms_norm_error;
  }
  py::dict d;
  d["lambda"] = lam;
  d["mu"] = mu;
  d["rms_norm_error"] = rms;
  return d;
}

// The calibrated inputs of (n, 3) arrays of outputs, through ApplyCalibration (what
// `strapcal apply` writes): a triad is applied when its calibration is given and its
// array is not None; the rate (rad/s) is less G f when the gyro has a g-sensitivity,
// f the calibrated specific force (m/s^2) of the same sample, which then needs the
// accelerometer array and calibration.
std::pair<py::object, py::object> ApplyTriads(const TriadCalibration* gyro, const TriadCalibration* accel,
                                              py::handle gyro_samples, py::handle accel_samples) {
  const bool want_g = gyro && !gyro_samples.is_none(), want_a = accel && !accel_samples.is_none();
  const bool with_g = want_g && gyro->g_sensitivity;
  if (with_g && !accel)
    throw Error("the gyro calibration has a g-sensitivity G and the result no accelerometer calibration to give the "
                "specific force");
  if (with_g && accel_samples.is_none())
    throw UsageError("the gyro calibration has a g-sensitivity G: its rate is corrected by G f, f the specific force "
                     "of the same sample; give the accelerometer outputs too (accel=...)");
  const bool read_a = want_a || with_g;
  CArray yg, ya;
  auto take = [](py::handle h, const char* name) {
    CArray y = AsCArray(h, name);
    if (y.ndim() != 2 || y.shape(1) != 3)
      throw UsageError(fmt::format("{}: expected shape (n, 3) (samples x axes x, y, z)", name));
    return y;
  };
  if (want_g) yg = take(gyro_samples, "gyro");
  if (read_a) ya = take(accel_samples, "accel");
  if (want_g && read_a && ya.shape(0) != yg.shape(0))
    throw UsageError(fmt::format("gyro has {} samples and accel {}; give the outputs of the same samples",
                                 yg.shape(0), ya.shape(0)));
  const std::size_t n = static_cast<std::size_t>(want_g ? yg.shape(0) : read_a ? ya.shape(0) : 0);
  py::array_t<double> og({want_g ? n : 0, std::size_t{3}}), oa({want_a ? n : 0, std::size_t{3}});
  const double* pg = want_g ? yg.data() : nullptr;
  const double* pa = read_a ? ya.data() : nullptr;
  double* qg = og.mutable_data();
  double* qa = oa.mutable_data();
  {
    py::gil_scoped_release nogil;
    const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d g = pg ? Eigen::Vector3d(pg[3 * i], pg[3 * i + 1], pg[3 * i + 2]) : zero;
      const Eigen::Vector3d a = pa ? Eigen::Vector3d(pa[3 * i], pa[3 * i + 1], pa[3 * i + 2]) : zero;
      Eigen::Vector3d w, f;
      ApplyCalibration(want_g ? gyro : nullptr, read_a ? accel : nullptr, g, a, &w, &f);
      for (int k = 0; k < 3; ++k) {
        if (want_g) qg[3 * i + k] = w(k);
        if (want_a) qa[3 * i + k] = f(k);
      }
    }
  }
  return {want_g ? py::object(og) : py::object(py::none()), want_a ? py::object(oa) : py::object(py::none())};
}

struct Simulation {
  std::shared_ptr<Recording> recording;
  std::shared_ptr<Session> session;
  std::string truth_json;
};

py::dict CurveDict(const AllanCurve& c) {
  py::dict d;
  d["name"] = c.name;
  d["unit"] = c.unit;
  d["tau_s"] = py::array(py::cast(c.tau_s));
  d["adev"] = py::array(py::cast(c.adev));
  d["adev_low"] = py::array(py::cast(c.adev_low));
  d["adev_high"] = py::array(py::cast(c.adev_high));
  d["edf"] = py::array(py::cast(c.edf));
  d["n_clusters"] = py::array(py::cast(c.n_clusters));
  py::dict terms;
  const std::pair<const char*, const AllanTerm*> ts[] = {
      {"quantization", &c.terms.quantization},         {"white_noise_density", &c.terms.white_noise_density},
      {"bias_instability", &c.terms.bias_instability}, {"random_walk", &c.terms.random_walk},
      {"rate_ramp", &c.terms.rate_ramp}};
  for (const auto& [name, t] : ts)
    terms[name] = py::dict(py::arg("value") = t->value, py::arg("sd") = t->sd, py::arg("tau_min_s") = t->tau_min_s,
                           py::arg("tau_max_s") = t->tau_max_s, py::arg("unit") = t->unit);
  d["terms"] = terms;
  return d;
}

// One triad's noise model of the rests (FitRestNoise, docs/theory.md §15.7) as a
// dict, figures in the unit of the samples (counts): per term the figures used,
// the rests' fit and its 1σ (NaN where it gave none), the source of each axis's
// term and whether the rests determined it.
py::dict RestNoiseDict(const TriadNoiseModel& m) {
  using Field = double ChannelNoiseFigures::*;
  const std::pair<const char*, Field> terms[] = {{"white_noise_density", &ChannelNoiseFigures::white_noise_density},
                                                 {"bias_instability", &ChannelNoiseFigures::bias_instability},
                                                 {"random_walk", &ChannelNoiseFigures::random_walk}};
  auto axes = [](const std::array<ChannelNoiseFigures, 3>& f, Field x) {
    return Vec(Eigen::Vector3d(f[0].*x, f[1].*x, f[2].*x));
  };
  py::dict d, fitted, fitted_sd, source, determined;
  for (std::size_t j = 0; j < 3; ++j) {
    const auto& [name, x] = terms[j];
    d[name] = axes(m.figures, x);
    fitted[name] = axes(m.fitted, x);
    fitted_sd[name] = axes(m.fitted_sd, x);
    py::list s, det;
    for (std::size_t i = 0; i < 3; ++i) {
      s.append(ToString(m.source[j][i]));
      det.append(m.source[j][i] == NoiseSource::kRests);
    }
    source[name] = s;
    determined[name] = det;
  }
  d["fitted"] = fitted;
  d["fitted_sd"] = fitted_sd;
  d["source"] = source;
  d["determined"] = determined;
  d["rests"] = m.rests;
  d["shortest_rest_s"] = m.shortest_rest_s;
  d["longest_rest_s"] = m.longest_rest_s;
  d["noise_source"] = m.Source();
  d["description"] = m.Describe();
  return d;
}

}  // namespace

PYBIND11_MODULE(_strapcal, m) {
  m.doc() = "strapcal: calibration of strapdown IMUs (the compiled part; use the package `strapcal`)";

  g_error = PyErr_NewExceptionWithDoc(
      "strapcal.Error",
      "Bad input data or a calibration that could not be done (the CLI's exit code 1). The message is the "
      "CLI's; exit_code, file, line and column (0 when unknown) locate it.",
      PyExc_Exception, nullptr);
  g_usage_error = PyErr_NewExceptionWithDoc(
      "strapcal.UsageError", "Bad options or arguments (the CLI's exit code 2); a subclass of Error.", g_error,
      nullptr);
  m.attr("Error") = py::handle(g_error);
  m.attr("UsageError") = py::handle(g_usage_error);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const UsageError& e) {
      Raise(g_usage_error, e);
    } catch (const Error& e) {
      Raise(g_error, e);
    }
  });

  py::class_<Recording, std::shared_ptr<Recording>>(m, "Recording", py::dynamic_attr(),
                                                      "Time-stamped raw outputs of both triads. t (s); gyro and accel "
                                                      "(n, 3) in the recording's unit (counts, or rad/s and m/s^2).")
      .def(py::init([](py::handle t, py::handle gyro, py::handle accel, const std::string& source) {
             return RecordingOfArrays(t, gyro, accel, source);
           }),
           py::arg("t"), py::arg("gyro"), py::arg("accel"), py::arg("source") = "",
           "From arrays: t (n,) times (s), strictly increasing; gyro, accel (n, 3) outputs (counts or SI). "
           "C-contiguous float64 arrays are used without a copy (kept alive by the Recording); others are "
           "copied once. Raises UsageError for bad shapes, Error for non-finite values or time not increasing.")
      .def_property_readonly("t", [](py::object self) {
        const auto& r = self.cast<const Recording&>();
        return ColumnArray(r.t.data(), r.size(), 1, self);
      }, "Times (s), read-only view (n,)")
      .def_property_readonly("gyro", [](py::object self) {
        const auto& r = self.cast<const Recording&>();
        return ColumnArray(r.gyro.data() ? r.gyro.data()->data() : nullptr, r.size(), 3, self);
      }, "Gyro outputs (n, 3), read-only view (the recording's unit)")
      .def_property_readonly("accel", [](py::object self) {
        const auto& r = self.cast<const Recording&>();
        return ColumnArray(r.accel.data() ? r.accel.data()->data() : nullptr, r.size(), 3, self);
      }, "Accelerometer outputs (n, 3), read-only view (the recording's unit)")
      .def_property_readonly("source", [](const Recording& r) { return r.source; })
      .def_property_readonly("is_view", [](const Recording& r) { return r.t.is_view(); },
                             "True when the samples are the caller's arrays (no copy was made)")
      .def("__len__", [](const Recording& r) { return r.size(); });

  py::class_<Session, std::shared_ptr<Session>>(m, "Session",
                                                  "Where a recording's positions and rotations are (docs/session.md)")
      .def_static("load", [](py::handle p) { return std::make_shared<Session>(LoadSession(PathOf(p))); },
                  py::arg("path"), "Reads session.json (the file or its directory)")
      .def_static("from_json", [](const std::string& text, const std::string& name) {
        return std::make_shared<Session>(SessionFromJsonText(text, name));
      }, py::arg("text"), py::arg("name") = "session.json")
      .def("to_json", [](const Session& s) { return ToJson(s); })
      .def("save", [](const Session& s, py::handle p) { SaveSession(s, PathOf(p)); }, py::arg("path"))
      .def_property_readonly("positions", [](const Session& s) {
        py::list l;
        for (const auto& p : s.positions) l.append(py::make_tuple(p.label, p.start_s, p.end_s));
        return l;
      }, "(label, start (s), end (s)) of each static position")
      .def_property_readonly("rotations", [](const Session& s) {
        py::list l;
        for (const auto& r : s.rotations) l.append(py::make_tuple(r.label, r.start_s, r.end_s));
        return l;
      }, "(label, start (s), end (s)) of each rotation")
      .def_property_readonly("sample_rate_hz", [](const Session& s) { return s.sample_rate_hz; })
      .def_property_readonly("source", [](const Session& s) { return s.source; });

  py::class_<Simulation>(m, "Simulation", "A simulated session: its recording (counts) and the truth")
      .def_readonly("recording", &Simulation::recording)
      .def_readonly("session", &Simulation::session)
      .def_readonly("truth_json", &Simulation::truth_json, "truth.json of `strapcal simulate`");

  m.def("simulate", [](py::kwargs kw) {
    SimulationSpec spec;
    ApplySimulationSettings(JsonOf(kw), "", &spec);
    Simulation s;
    s.recording = std::make_shared<Recording>();
    SimulationTruth truth;
    {
      py::gil_scoped_release nogil;
      s.session = std::make_shared<Session>(SimulateRecording(spec, s.recording.get(), &truth));
    }
    s.truth_json = TruthToJson(truth, spec.ResolveProcedure().name);
    return s;
  });

  m.def("read", [](py::handle paths, py::kwargs kw) {
    ReaderOptions o;
    ApplyReaderSettings(JsonOf(kw), "", &o);
    const auto files = PathsOf(paths);
    auto r = std::make_shared<Recording>();
    ReadReport rep;
    {
      py::gil_scoped_release nogil;
      *r = ReadRecording(files, o, &rep);
    }
    return py::make_tuple(r, rep.skipped, rep.Summary());
  });

  m.def("detect", [](std::shared_ptr<Recording> rec, py::kwargs kw) {
    CalibrateOptions o;
    ApplyCalibrateSettings(JsonOf(kw), "", &o);
    if (o.gravity_mps2) o.detector.reference = *o.gravity_mps2;
    StaticDetection d;
    {
      py::gil_scoped_release nogil;
      d = DetectStatic(*rec, o.detector);
    }
    py::list iv;
    for (const auto& i : d.intervals) iv.append(py::make_tuple(i.mean.start_s, i.mean.end_s, i.i0, i.i1));
    py::dict out;
    out["intervals"] = iv;
    out["multiplier"] = d.multiplier;
    out["threshold"] = d.threshold;
    out["init_variance"] = d.init_variance;
    out["report"] = d.BriefReport();
    out["json"] = ToJson(d, rec->source, ValueUnit::kCounts, ValueUnit::kCounts);
    out["session"] = std::make_shared<Session>(SessionTemplate(*rec, d));
    return out;
  });

  py::class_<CalibrationResult, std::shared_ptr<CalibrationResult>>(m, "Result", "A calibration's result")
      .def_static("load", [](py::handle p) { return std::make_shared<CalibrationResult>(LoadCalibration(PathOf(p))); })
      .def_static("from_json", [](const std::string& t, const std::string& name) {
        return std::make_shared<CalibrationResult>(CalibrationFromJson(t, name));
      }, py::arg("text"), py::arg("name") = "result.json")
      .def_property_readonly("status", [](const CalibrationResult& r) { return std::string(ToString(r.status)); })
      .def_property_readonly("converged", [](const CalibrationResult& r) { return r.status == CalibrationStatus::kConverged; })
      .def_property_readonly("message", [](const CalibrationResult& r) { return r.message; })
      .def_property_readonly("method", [](const CalibrationResult& r) { return r.method; })
      .def_property_readonly("source", [](const CalibrationResult& r) { return r.source; })
      .def_property_readonly("warnings", [](const CalibrationResult& r) { return r.warnings; })
      .def_property_readonly("positions", [](const CalibrationResult& r) { return r.positions; })
      .def_property_readonly("gyro", [](const CalibrationResult& r) { return TriadDict(r.gyro); })
      .def_property_readonly("accel", [](const CalibrationResult& r) { return TriadDict(r.accel); })
      .def("trace", [](const CalibrationResult& r, const std::string& sensor) {
        if (sensor != "gyro" && sensor != "accel")
          throw UsageError(fmt::format("unknown sensor \"{}\"; expected gyro or accel", sensor));
        return TraceDict(sensor == "gyro" ? r.gyro : r.accel);
      }, py::arg("sensor"))
      .def("brief_report", [](const CalibrationResult& r) { return r.BriefReport(); })
      .def("full_report", [](const CalibrationResult& r) { return r.FullReport(); })
      .def("to_json", [](const CalibrationResult& r) { return ToJson(r); })
      .def("apply_triad", [](const CalibrationResult& r, const std::string& sensor, py::handle samples) {
        const auto& c = sensor == "gyro" ? r.gyro : sensor == "accel" ? r.accel : std::optional<TriadCalibration>{};
        if (sensor != "gyro" && sensor != "accel")
          throw UsageError(fmt::format("unknown sensor \"{}\"; expected gyro or accel", sensor));
        if (!c || !c->converged())
          throw Error(fmt::format("the result has no {} calibration to apply", sensor == "gyro" ? "gyro" : "accelerometer"));
        const TriadCalibration* acc = r.accel && r.accel->converged() ? &*r.accel : nullptr;
        if (sensor == "accel") return ApplyTriads(nullptr, acc, py::none(), samples).second;
        return ApplyTriads(&*c, acc, samples, py::none()).first;  // a gyro with G: apply_triads
      }, py::arg("sensor"), py::arg("samples"))
      .def("apply_triads", [](const CalibrationResult& r, py::handle gyro, py::handle accel) {
        // Both triads of the same samples: the gyro's G takes the calibrated specific force.
        const TriadCalibration* g = r.gyro && r.gyro->converged() ? &*r.gyro : nullptr;
        const TriadCalibration* a = r.accel && r.accel->converged() ? &*r.accel : nullptr;
        auto [w, f] = ApplyTriads(g, a, gyro, accel);
        return py::make_tuple(w, f);
      }, py::arg("gyro"), py::arg("accel"));

  m.def("calibrate_recording", [](std::shared_ptr<Recording> rec, std::shared_ptr<Session> session,
                                  py::object prior, py::dict settings) {
    CalibrateOptions o;
    ApplyCalibrateSettings(JsonOf(settings), "", &o);
    const Prior p = PriorOf(prior);
    auto r = std::make_shared<CalibrationResult>();
    py::gil_scoped_release nogil;
    *r = session ? Calibrate(*session, *rec, o, p) : Calibrate(*rec, o, p);
    return r;
  });

  m.def("calibrate_input", [](py::handle input, py::object session, py::object prior, py::kwargs kw) {
    py::dict reader, rest;
    SplitReader(kw, &reader, &rest);
    CalibrateOptions o;
    ApplyCalibrateSettings(JsonOf(rest), "", &o);
    const ReaderOverride ro = ReaderOverrideOf(reader);
    const Prior p = PriorOf(prior);
    const auto in = PathsOf(input);
    const std::string sf = session.is_none() ? "" : PathOf(session);
    auto r = std::make_shared<CalibrationResult>();
    py::gil_scoped_release nogil;
    *r = CalibrateInput(in, sf, o, p, ro);
    return r;
  });

  // calibrate --thermal: the sessions (or one ramp session) fitted across temperature; the
  // result file's text (with its "thermal" object), or the status and message when it stopped.
  m.def("calibrate_thermal", [](py::handle input, py::object prior, py::dict thermal, py::kwargs kw) {
    py::dict reader, rest;
    SplitReader(kw, &reader, &rest);
    CalibrateOptions o;
    ApplyCalibrateSettings(JsonOf(rest), "", &o);
    ThermalOptions t;
    ApplyThermalSettings(JsonOf(thermal), "thermal", &t);
    const ReaderOverride ro = ReaderOverrideOf(reader);
    const Prior p = PriorOf(prior);
    const auto in = PathsOf(input);
    ThermalResult r;
    {
      py::gil_scoped_release nogil;
      r = CalibrateThermal(in, o, t, p, ro);
    }
    return py::make_tuple(ToString(r.status), r.message, r.converged() ? ToJson(r) : std::string());
  });

  // Raw outputs (counts) at temperatures temp_c (deg C) and times t (s) brought to the
  // calibration's reference temperature (ThermalCorrector), every temperature checked
  // against the range first: an Error and no output when one is outside it.
  m.def("thermal_correct", [](const std::string& text, const std::string& name, py::handle t, py::handle temp_c,
                              py::handle gyro, py::handle accel, std::optional<double> allow) {
    const std::optional<ThermalModel> model = ThermalModelFromJsonText(text, name);
    if (!model) throw UsageError(name + ": the calibration has no thermal terms");
    const CArray tc = AsCArray(temp_c, "temp_c");
    if (tc.ndim() != 1) throw UsageError("temp_c: expected shape (n,) (deg C per sample)");
    const std::size_t n = static_cast<std::size_t>(tc.shape(0));
    CArray tt;
    if (!t.is_none()) {
      tt = AsCArray(t, "t");
      if (tt.ndim() != 1 || static_cast<std::size_t>(tt.shape(0)) != n)
        throw UsageError(fmt::format("t: expected shape ({},) (s), one time per temperature", n));
    }
    auto take = [n](py::handle h, const char* what) {
      py::array_t<double> out;
      if (h.is_none()) return out;
      const CArray y = AsCArray(h, what);
      if (y.ndim() != 2 || y.shape(1) != 3 || static_cast<std::size_t>(y.shape(0)) != n)
        throw UsageError(fmt::format("{}: expected shape ({}, 3), one row per temperature", what, n));
      out = py::array_t<double>({n, std::size_t{3}});
      std::copy(y.data(), y.data() + 3 * n, out.mutable_data());
      return out;
    };
    py::array_t<double> g = take(gyro, "gyro"), a = take(accel, "accel");
    ThermalCorrector corr(*model, allow);
    const double* pt = tc.data();
    for (std::size_t i = 0; i < n; ++i) {
      if (!std::isfinite(pt[i]))
        throw Error(fmt::format("temp_c[{}]: expected a finite temperature (deg C), found {}", i, pt[i]));
      if (const std::string why = corr.RangeProblem(pt[i]); !why.empty()) throw Error(fmt::format("temp_c[{}]: {}", i, why));
    }
    if (model->HasRateTerm() && t.is_none())
      throw UsageError("the thermal terms have a dT/dt term: give the samples' times t (s)");
    double* qg = gyro.is_none() ? nullptr : g.mutable_data();
    double* qa = accel.is_none() ? nullptr : a.mutable_data();
    for (std::size_t i = 0; i < n; ++i) {
      Eigen::Vector3d yg = qg ? Eigen::Vector3d(qg[3 * i], qg[3 * i + 1], qg[3 * i + 2]) : Eigen::Vector3d::Zero();
      Eigen::Vector3d ya = qa ? Eigen::Vector3d(qa[3 * i], qa[3 * i + 1], qa[3 * i + 2]) : Eigen::Vector3d::Zero();
      corr.Correct(t.is_none() ? static_cast<double>(i) : tt.data()[i], pt[i], qg ? &yg : nullptr, qa ? &ya : nullptr);
      for (int k = 0; k < 3; ++k) {
        if (qg) qg[3 * i + k] = yg(k);
        if (qa) qa[3 * i + k] = ya(k);
      }
    }
    return py::make_tuple(gyro.is_none() ? py::object(py::none()) : py::object(g),
                          accel.is_none() ? py::object(py::none()) : py::object(a));
  }, py::arg("text"), py::arg("name"), py::arg("t"), py::arg("temp_c"), py::arg("gyro"), py::arg("accel"),
     py::arg("allow_extrapolation_c") = py::none());

  m.def("recording_of_arrays", &RecordingOfArrays, py::arg("t"), py::arg("gyro"), py::arg("accel"),
        py::arg("source") = "");

  m.def("allan", [](py::handle samples, double rate_hz, const std::string& taus, const std::string& unit,
                    std::vector<std::string> names) {
    CArray a = AsCArray(samples, "samples");
    if (a.ndim() != 1 && a.ndim() != 2) throw UsageError("samples: expected a 1-D array or an (n, channels) array");
    const std::size_t n = static_cast<std::size_t>(a.shape(0)), k = a.ndim() == 1 ? 1 : static_cast<std::size_t>(a.shape(1));
    AllanOptions o;
    o.sample_rate_hz = rate_hz;
    o.taus = ParseTauSelection(taus, &o.taus_per_decade);
    std::vector<AllanInput> ch(k);
    const double* d = a.data();
    for (std::size_t c = 0; c < k; ++c) {  // one copy per channel: Allan() works in place
      ch[c].name = c < names.size() ? names[c] : k == 1 ? "x" : std::string(1, "xyzuvw"[c % 6]);
      ch[c].unit = unit;
      ch[c].samples.resize(n);
      for (std::size_t i = 0; i < n; ++i) ch[c].samples[i] = d[i * k + c];
    }
    AllanResult r;
    {
      py::gil_scoped_release nogil;
      r = Allan(std::move(ch), o);
    }
    py::list out;
    for (const auto& c : r.channels) out.append(CurveDict(c));
    return out;
  });

  m.def("compare", [](std::vector<std::shared_ptr<CalibrationResult>> results, std::vector<std::string> labels,
                      py::object truth_json) {
    std::vector<CalibrationResult> rs;
    for (const auto& r : results) rs.push_back(*r);
    std::optional<ImuModel> truth;
    if (!truth_json.is_none()) truth = ImuModelFromJsonText(truth_json.cast<std::string>(), "truth");
    const Comparison c = Compare(rs, labels, truth);
    return py::make_tuple(c.Table(), c.ToJson(), c.ToCsv());
  });

  m.def("calibrate_many", [](py::object manifest, const std::string& out, int jobs, bool retry_failed,
                             py::object progress, const std::string& base_dir) {
    Manifest mf;
    if (IsPath(manifest)) mf = LoadManifest(PathOf(manifest));
    else mf = ManifestFromJsonText(JsonOf(manifest), "<manifest>",
                                   base_dir.empty() ? std::filesystem::current_path().string() : base_dir);
    BatchOptions o;
    o.out_dir = out;
    o.jobs = jobs;
    o.retry_failed = retry_failed;
    o.keep_results = true;
    if (!progress.is_none())
      o.progress = [progress](const BatchProgress& p) {
        py::gil_scoped_acquire gil;
        try {
          progress(p.done, p.total, p.failed, p.elapsed_s);
        } catch (py::error_already_set& e) {
          e.discard_as_unraisable("strapcal.calibrate_many progress callback");
        }
      };
    BatchSummary s;
    {
      py::gil_scoped_release nogil;
      s = RunBatch(mf, o);
    }
    py::list results;
    for (const auto& u : s.units) results.append(u.result_json);
    return py::make_tuple(s.ToJson(), s.ToCsv(), results);
  });

  m.def("fit_rest_noise", [](std::shared_ptr<Recording> rec, std::shared_ptr<Session> session, py::object prior,
                             py::dict settings, const std::string& use, double min_value_to_sd, double rate_tolerance) {
    CalibrateOptions o;
    ApplyCalibrateSettings(JsonOf(settings), "", &o);
    RestNoiseOptions no;
    no.use = ParsePositionNoise(use);
    no.min_value_to_sd = min_value_to_sd;
    no.rate_tolerance = rate_tolerance;
    if (const std::string e = no.Validate(); !e.empty()) throw UsageError(e);
    // The prior as calibrate takes it: the given one, else the session's nominal values, per triad.
    const Prior p = PriorOf(prior);
    ImuModel spec;
    const std::optional<ImuModel> nominal = session ? session->nominal : std::nullopt;
    if (p.gyro) spec.gyro = *p.gyro;
    else if (nominal) spec.gyro = nominal->gyro;
    if (p.accel) spec.accel = *p.accel;
    else if (nominal) spec.accel = nominal->accel;
    RestNoiseResult fit;
    std::vector<StaticInterval> rests;
    {
      py::gil_scoped_release nogil;
      if (session) {  // the session's windows, as calibrate averages them
        Session s = *session;
        ResolveWindows(&s, *rec);
        CheckSessionWindows(s, *rec);
        rests = AverageSessionWindows(*rec, s, o.trim_s, 20, &spec);
      } else {
        if (o.gravity_mps2) o.detector.reference = *o.gravity_mps2;
        rests = DetectStatic(*rec, o.detector).intervals;
      }
      fit = FitRestNoise(*rec, rests, spec, no);
    }
    py::list windows;
    for (const auto& iv : rests) windows.append(py::make_tuple(iv.mean.start_s, iv.mean.end_s));
    py::dict out;
    out["gyro"] = RestNoiseDict(fit.gyro);
    out["accel"] = RestNoiseDict(fit.accel);
    out["sample_rate_hz"] = fit.sample_rate_hz;
    out["skipped"] = fit.skipped;
    out["rests"] = windows;
    out["report"] = fit.BriefReport();
    out["full_report"] = fit.FullReport();
    return out;
  }, py::arg("recording"), py::arg("session"), py::arg("prior"), py::arg("settings"), py::arg("use") = "correlated",
     py::arg("min_value_to_sd") = 4.0, py::arg("rate_tolerance") = 0.01);

  m.def("reader_setting_names", &ReaderSettingNames);
  m.def("calibrate_setting_names", &CalibrateSettingNames);
  m.def("simulation_setting_names", &SimulationSettingNames);
  m.def("thermal_setting_names", &ThermalSettingNames);
}
