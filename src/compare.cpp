#include "strapcal/compare.hpp"

#include <cmath>
#include <fmt/format.h>
#include <limits>
#include <nlohmann/json.hpp>

#include "strapcal/error.hpp"
#include "strapcal/units.hpp"

namespace strapcal {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Engineering unit of a bias-equivalent input.
double ToEng(Sensor s, double si) { return s == Sensor::kGyro ? units::RadpsToDegph(si) : units::MpssToMicroG(si); }
const char* EngUnit(Sensor s) { return s == Sensor::kGyro ? "deg/h" : "ug"; }
double ToPaper(Sensor s, double k) { return s == Sensor::kGyro ? k * units::kDegPerHour : k; }
const char* PaperUnit(Sensor s) { return s == Sensor::kGyro ? "counts per deg/h" : "counts per m/s^2"; }

}  // namespace

Comparison Compare(const std::vector<CalibrationResult>& results, const std::vector<std::string>& labels,
                   const std::optional<ImuModel>& truth, const CompareOptions& options) {
  if (results.empty()) throw UsageError("give at least one result file");
  Comparison c;
  c.has_truth = truth.has_value();
  for (std::size_t i = 0; i < results.size(); ++i)
    c.methods.push_back(i < labels.size() && !labels[i].empty() ? labels[i] : results[i].method);
  for (std::size_t i = 1; i < results.size(); ++i)
    if (std::abs(results[i].site.latitude_deg - results[0].site.latitude_deg) > 0.01)
      throw Error(fmt::format("{} was taken at latitude {} deg and {} at {} deg; these are not the same site",
                              c.methods[0], results[0].site.latitude_deg, c.methods[i], results[i].site.latitude_deg));
  for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
    std::vector<std::size_t> have;
    for (std::size_t i = 0; i < results.size(); ++i)
      if ((s == Sensor::kGyro ? results[i].gyro : results[i].accel).has_value()) have.push_back(i);
    if (have.empty()) continue;
    const auto& ref = *(s == Sensor::kGyro ? results[have[0]].gyro : results[have[0]].accel);
    for (std::size_t i : have) {
      const auto& t = *(s == Sensor::kGyro ? results[i].gyro : results[i].accel);
      for (int a = 0; a < 3; ++a) {
        const double r = t.scale_factor(a) / ref.scale_factor(a);
        if (!(r > 0.9 && r < 1.1))
          throw Error(fmt::format(
              "{} {} scale factor {} is {:.4g} in {} but {:.4g} in {}; the results are not of the same IMU",
              ToString(s), "xyz"[a], PaperUnit(s), ToPaper(s, ref.scale_factor(a)), c.methods[have[0]],
              ToPaper(s, t.scale_factor(a)), c.methods[i]));
      }
    }
    for (int a = 0; a < 3; ++a) {
      ComparisonChannel ch;
      ch.sensor = s;
      ch.axis = a;
      const TriadModel* tm = truth ? &truth->triad(s) : nullptr;
      if (tm) {
        ch.truth_scale_factor = tm->scale_factor(a);
        ch.truth_bias_counts = tm->bias(a);
      }
      for (std::size_t i : have) {
        const auto& t = *(s == Sensor::kGyro ? results[i].gyro : results[i].accel);
        ComparisonEntry e;
        e.method = c.methods[i];
        const double K = t.scale_factor(a);
        e.scale_factor = K;
        e.scale_factor_paper = ToPaper(s, K);
        e.scale_factor_sd_ppm = t.scale_factor_sd(a) / std::abs(K) * 1e6;
        e.bias_counts = t.bias(a);
        e.bias_sd_counts = t.bias_sd(a);
        e.bias_eng = ToEng(s, t.bias(a) / K);
        e.bias_sd_eng = std::abs(ToEng(s, t.bias_sd(a) / K));
        e.scale_factor_error_ppm = e.scale_factor_error_sigma = e.bias_error_eng = e.bias_error_sigma = kNaN;
        // Signs first: a reversed axis is not a small ppm difference.
        const double Kref = tm ? tm->scale_factor(a) : (ch.entries.empty() ? K : ch.entries[0].scale_factor);
        if ((K > 0) != (Kref > 0))
          throw Error(fmt::format("{} {} scale factor: {} has {:.7g}, {} has {:.7g}: opposite signs, a reversed axis (a "
                                  "sign or mounting error), not a small difference; check the axis before comparing",
                                  ToString(s), "xyz"[a], e.method, K, tm ? "truth" : ch.entries[0].method, Kref));
        if (tm) {
          const double Kt = tm->scale_factor(a);
          // Positive: a larger |K| than truth (the paper's sign convention).
          e.scale_factor_error_ppm = (std::abs(K) - std::abs(Kt)) / std::abs(Kt) * 1e6;
          e.scale_factor_error_sigma = (std::abs(K) - std::abs(Kt)) / t.scale_factor_sd(a);
          // Bias error compared as bias-equivalent input, with the true K.
          e.bias_error_eng = ToEng(s, t.bias(a) / K - tm->bias(a) / Kt);
          double sd = e.bias_sd_eng;
          if (!options.truth_source.empty() && results[i].source != options.truth_source)
            sd = std::hypot(sd, std::abs(ToEng(s, s == Sensor::kGyro ? options.gyro_bias_repeatability_radps
                                                                     : options.accel_bias_repeatability_mps2)));
          e.bias_error_sigma = e.bias_error_eng / sd;
        }
        ch.entries.push_back(e);
      }
      for (std::size_t j = 1; j < ch.entries.size(); ++j) {
        const auto& A = ch.entries[0];
        const auto& B = ch.entries[j];
        ComparisonDifference d;
        d.different_sessions = results[have[0]].source != results[have[j]].source;
        const double rep = ToEng(s, s == Sensor::kGyro ? options.gyro_bias_repeatability_radps
                                                       : options.accel_bias_repeatability_mps2);
        d.a = A.method;
        d.b = B.method;
        d.scale_factor_ppm = (std::abs(B.scale_factor) - std::abs(A.scale_factor)) / std::abs(A.scale_factor) * 1e6;
        d.scale_factor_sd_ppm = std::hypot(A.scale_factor_sd_ppm, B.scale_factor_sd_ppm);
        d.scale_factor_sigma = d.scale_factor_ppm / d.scale_factor_sd_ppm;
        d.bias_eng = B.bias_eng - A.bias_eng;
        d.bias_sd_eng = std::hypot(A.bias_sd_eng, B.bias_sd_eng);
        if (d.different_sessions) d.bias_sd_eng = std::hypot(d.bias_sd_eng, std::sqrt(2.0) * rep);
        d.bias_sigma = d.bias_eng / d.bias_sd_eng;
        ch.differences.push_back(d);
      }
      c.channels.push_back(std::move(ch));
    }
  }
  if (c.channels.empty()) throw Error("none of the results holds a gyro or an accel calibration");
  if (options.gyro_bias_repeatability_radps > 0 || options.accel_bias_repeatability_mps2 > 0)
    c.repeatability_note = fmt::format(
        "Bias differences between sessions include a bias repeatability of {:.5f} deg/h (gyro) and {:.2f} ug (accel) "
        "per session in their combined sigma.",
        units::RadpsToDegph(options.gyro_bias_repeatability_radps),
        units::MpssToMicroG(options.accel_bias_repeatability_mps2));
  return c;
}

std::string Comparison::Table() const {
  std::string out;
  if (!repeatability_note.empty()) out += repeatability_note + "\n";
  Sensor last = Sensor::kAccel;
  bool first = true;
  for (const auto& ch : channels) {
    if (first || ch.sensor != last) {
      out += fmt::format("\n{} ({} ; bias in counts and {})\n", ch.sensor == Sensor::kGyro ? "Gyros" : "Accelerometers",
                         PaperUnit(ch.sensor), EngUnit(ch.sensor));
      out += fmt::format("  {:<2} {:<18} {:>16} {:>10} {:>14} {:>12} {:>10}", "", "method", "scale factor",
                         "sd ppm", "bias counts", fmt::format("bias {}", EngUnit(ch.sensor)), "sd");
      if (has_truth) out += fmt::format(" {:>11} {:>7} {:>11} {:>7}", "err ppm", "err/sd", fmt::format("err {}", EngUnit(ch.sensor)), "err/sd");
      out += "\n";
      first = false;
      last = ch.sensor;
    }
    const char ax = "xyz"[ch.axis];
    if (ch.truth_scale_factor)
      out += fmt::format("  {:<2} {:<18} {:>16.7f} {:>10} {:>14.6f} {:>12.5f}\n", ax, "truth",
                         ToPaper(ch.sensor, *ch.truth_scale_factor), "", *ch.truth_bias_counts,
                         ToEng(ch.sensor, *ch.truth_bias_counts / *ch.truth_scale_factor));
    for (const auto& e : ch.entries) {
      out += fmt::format("  {:<2} {:<18} {:>16.7f} {:>10.2f} {:>14.6f} {:>12.5f} {:>10.5f}", ax, e.method,
                         e.scale_factor_paper, e.scale_factor_sd_ppm, e.bias_counts, e.bias_eng, e.bias_sd_eng);
      if (has_truth)
        out += fmt::format(" {:>11.2f} {:>7.2f} {:>11.5f} {:>7.2f}", e.scale_factor_error_ppm, e.scale_factor_error_sigma,
                           e.bias_error_eng, e.bias_error_sigma);
      out += "\n";
    }
    for (const auto& d : ch.differences)
      out += fmt::format("  {:<2} {:<18} dSF {:+.2f} ppm (sd {:.2f}, {:+.2f} sigma)   dB {:+.5f} {} (sd {:.5f}, {:+.2f} sigma)\n",
                         ax, d.b + " - " + d.a, d.scale_factor_ppm, d.scale_factor_sd_ppm, d.scale_factor_sigma,
                         d.bias_eng, EngUnit(ch.sensor), d.bias_sd_eng, d.bias_sigma);
  }
  return out;
}

std::string Comparison::ToJson() const {
  nlohmann::json j;
  j["format"] = "strapcal-comparison";
  j["version"] = 1;
  j["methods"] = methods;
  auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); };
  nlohmann::json chs = nlohmann::json::array();
  for (const auto& ch : channels) {
    nlohmann::json c;
    c["sensor"] = ToString(ch.sensor);
    c["axis"] = std::string(1, "xyz"[ch.axis]);
    c["units"] = {{"scale_factor", "counts per rad/s | counts per m/s^2"},
                  {"scale_factor_paper", PaperUnit(ch.sensor)},
                  {"bias_eng", EngUnit(ch.sensor)}};
    if (ch.truth_scale_factor) c["truth"] = {{"scale_factor", *ch.truth_scale_factor}, {"bias_counts", *ch.truth_bias_counts}};
    for (const auto& e : ch.entries)
      c["estimates"].push_back({{"method", e.method}, {"scale_factor", e.scale_factor},
                                {"scale_factor_paper", e.scale_factor_paper}, {"scale_factor_sd_ppm", e.scale_factor_sd_ppm},
                                {"bias_counts", e.bias_counts}, {"bias_sd_counts", e.bias_sd_counts},
                                {"bias_eng", e.bias_eng}, {"bias_sd_eng", e.bias_sd_eng},
                                {"scale_factor_error_ppm", num(e.scale_factor_error_ppm)},
                                {"scale_factor_error_sigma", num(e.scale_factor_error_sigma)},
                                {"bias_error_eng", num(e.bias_error_eng)}, {"bias_error_sigma", num(e.bias_error_sigma)}});
    for (const auto& d : ch.differences)
      c["differences"].push_back({{"a", d.a}, {"b", d.b}, {"scale_factor_ppm", d.scale_factor_ppm},
                                  {"scale_factor_sd_ppm", d.scale_factor_sd_ppm}, {"scale_factor_sigma", d.scale_factor_sigma},
                                  {"bias_eng", d.bias_eng}, {"bias_sd_eng", d.bias_sd_eng}, {"bias_sigma", d.bias_sigma}});
    chs.push_back(c);
  }
  j["channels"] = chs;
  return j.dump(2) + "\n";
}

std::string Comparison::ToCsv() const {
  std::string out =
      "sensor,axis,method,scale_factor,scale_factor_paper,scale_factor_sd_ppm,bias_counts,bias_sd_counts,bias_eng,"
      "bias_sd_eng,bias_eng_unit,scale_factor_error_ppm,scale_factor_error_sigma,bias_error_eng,bias_error_sigma\n";
  auto f = [](double v) { return std::isfinite(v) ? fmt::format("{:.10g}", v) : std::string(); };
  for (const auto& ch : channels)
    for (const auto& e : ch.entries)
      out += fmt::format("{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n", ToString(ch.sensor), "xyz"[ch.axis], e.method,
                         f(e.scale_factor), f(e.scale_factor_paper), f(e.scale_factor_sd_ppm), f(e.bias_counts),
                         f(e.bias_sd_counts), f(e.bias_eng), f(e.bias_sd_eng), EngUnit(ch.sensor),
                         f(e.scale_factor_error_ppm), f(e.scale_factor_error_sigma), f(e.bias_error_eng),
                         f(e.bias_error_sigma));
  return out;
}

}  // namespace strapcal
