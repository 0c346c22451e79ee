// The same simulated IMU calibrated by every method: systematic (sys19,
// hand-sequence), norm (best6: NormLM m6 accelerometers + TiltAidedGyro m6)
// and traditional (rate test for the gyros + paper24 known attitude for the
// accelerometers). Prints, per term, the mean reported 1-sigma over the seeds
// (and the rms of error/sigma against the simulator's truth, as a check), and
// the session time each method needs: the table of docs/systematic.md.
//   build/bench/systematic_comparison_study [seeds=5]
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "strapcal/known_attitude.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/rate_table.hpp"
#include "systematic_support.hpp"

using namespace strapcal;
using namespace strapcal::sys_study;

namespace {

// One method's figures: per term, the sum of sigma and of (error/sigma)^2.
struct Column {
  std::map<std::string, double> sd, z2;
  int n = 0;
  double session_s = 0;
  void Add(const std::string& term, double sd_v, double err) {
    sd[term] += sd_v;
    z2[term] += (err / sd_v) * (err / sd_v);
  }
};

const char* kXyz = "xyz";

// Terms of a TriadCalibration against a truth triad (same convention), in the systematic terms' units.
void AddTriad(Column& c, const TriadCalibration& t, const TriadModel& truth, const Eigen::Vector3d& truth_bias,
              bool misalignment) {
  const std::string p = t.sensor == Sensor::kGyro ? "gyro_" : "accel_";
  for (int i = 0; i < 3; ++i) {
    const double K = t.scale_factor(i);
    c.Add(p + "bias_" + kXyz[i], std::abs(t.bias_sd(i) / K), t.bias(i) / K - truth_bias(i) / truth.scale_factor(i));
    c.Add(p + "scale_factor_" + kXyz[i], std::abs(t.scale_factor_sd(i) / K),
          (std::abs(K) - std::abs(truth.scale_factor(i))) / std::abs(truth.scale_factor(i)));
    if (misalignment && t.misalignment && t.misalignment_sd)
      for (int j = 0; j < 3; ++j)
        if (i != j && (*t.misalignment_sd)(i, j) > 0)
          c.Add(p + "misalignment_" + kXyz[i] + kXyz[j], (*t.misalignment_sd)(i, j),
                (*t.misalignment)(i, j) - truth.misalignment(i, j));
  }
}

double SessionEnd(const Session& s) {
  double e = 0;
  for (const auto& p : s.positions) e = std::max(e, p.end_s);
  for (const auto& r : s.rotations) e = std::max(e, r.end_s + 2.0);
  return e;
}

SimRun SimulateAt(const std::string& imu, const std::string& proc, std::uint64_t seed, SampleOutput out, double rate_hz,
                  std::uint64_t noise_seed) {
  SimRun r;
  r.imu = MakeImuPreset(imu, seed);  // the unit: the same for every method
  const Site site = Site::At(43.88, 220.0);
  SimulationOptions o;
  o.seed = noise_seed;
  o.rate_hz = rate_hz;
  o.output = out;
  r.session = Simulate(r.imu, ProcedurePreset(proc, site.latitude_deg), site, o,
                       [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                         r.rec.t.push_back(t);
                         r.rec.gyro.push_back(g);
                         r.rec.accel.push_back(a);
                       },
                       &r.truth);
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 5;
  const std::vector<std::string> methods = {"systematic sys19", "systematic hand", "norm best6", "traditional"};
  for (const char* imu : {"nav-fog", "tactical-fog"}) {
    std::map<std::string, Column> col;
    std::vector<std::string> order;
    for (int s = 1; s <= seeds; ++s) {
      const std::uint64_t unit = 40 + s;
      for (const char* proc : {"sys19", "hand-sequence"}) {
        const SimRun run = SimulateAt(imu, proc, unit, SampleOutput::kIncrements, 200, 7000 + s);
        SystematicOptions o;
        o.samples = SampleOutput::kIncrements;
        const SystematicResult res = SystematicCalibrate(run.rec, RestsFromSession(run.session, run.rec, o.samples),
                                                         run.session.site.value(), run.session.nominal.value(), o);
        const auto truth = TruthTerms(res, run.truth);
        Column& c = col[std::string("systematic ") + (proc[0] == 's' ? "sys19" : "hand")];
        for (const auto& t : res.terms) {
          c.Add(t.name, t.sd, t.value - truth.at(t.name));
          if (s == 1 && proc[0] == 's') order.push_back(t.name);
        }
        c.session_s = SessionEnd(run.session);
        ++c.n;
      }
      {  // norm: best6, accelerometers by NormLM m6, gyros tilt-aided m6
        const SimRun run = SimulateAt(imu, "best6", unit, SampleOutput::kRates, 50, 8000 + s);
        const auto pos = AveragePositions(run.rec, run.session, 2.0, 20, &run.session.nominal.value());
        NormOptions no;
        no.model = NormModel::kM6;  // six positions: the paper's model, K and B
        const TriadCalibration acc = NormLM(Sensor::kAccel, pos, run.session.site.value().gravity_mps2, run.session.nominal.value().accel, no);
        const TriadCalibration gyr = TiltAidedGyro(pos, acc, run.session.site.value(), run.session.nominal.value().gyro, no);
        Column& c = col["norm best6"];
        AddTriad(c, acc, TriangularEquivalent(run.truth.imu.accel), run.truth.accel_session_bias, true);
        AddTriad(c, gyr, TriangularEquivalent(run.truth.imu.gyro), run.truth.gyro_session_bias, true);
        c.session_s = SessionEnd(run.session);
        ++c.n;
      }
      {  // traditional: rate test (gyros) + paper24 known attitude (accelerometers)
        const SimRun rate = SimulateAt(imu, "rate", unit, SampleOutput::kRates, 50, 9000 + s);
        RateTestOptions ro;
        ro.sem_floor_counts = kFlickerFactor * 0.664 *
                              rate.session.nominal.value().gyro.bias_instability.cwiseProduct(
                                  rate.session.nominal.value().gyro.scale_factor.cwiseAbs());
        const RateTestResult rt = RateTestCalibrate(rate.rec, RateRunsFromSession(rate.session), rate.session.site.value(), ro);
        const SimRun p24 = SimulateAt(imu, "paper24", unit, SampleOutput::kRates, 50, 9500 + s);
        const auto pos = AveragePositions(p24.rec, p24.session, 2.0, 20, &p24.session.nominal.value());
        KnownAttitudeOptions ko;
        ko.sensor = Sensor::kAccel;
        const KnownAttitudeResult ka = KnownAttitudeCalibrate(pos, p24.session.site.value(), ko);
        Column& c = col["traditional"];
        AddTriad(c, rt.calibration, rate.truth.imu.gyro, rate.truth.gyro_session_bias, true);
        AddTriad(c, ka.calibration, p24.truth.imu.accel, p24.truth.accel_session_bias, true);
        c.session_s = SessionEnd(rate.session) + SessionEnd(p24.session);
        ++c.n;
      }
    }
    std::printf("\n%s, %d units (seeds), 43.88 deg: mean reported 1-sigma (rms error/sigma against truth)\n\n", imu,
                seeds);
    std::printf("| term | unit |");
    for (const auto& m : methods) std::printf(" %s |", m.c_str());
    std::printf("\n|---|---|");
    for (std::size_t i = 0; i < methods.size(); ++i) std::printf("---|");
    std::printf("\n");
    for (const auto& term : order) {
      const auto [k, unit] = Eng(term);
      std::printf("| %s | %s |", term.c_str(), unit);
      for (const auto& m : methods) {
        const Column& c = col[m];
        const auto it = c.sd.find(term);
        if (it == c.sd.end()) std::printf(" - |");
        else std::printf(" %.3g (%.2f) |", it->second / c.n * k, std::sqrt(c.z2.at(term) / c.n));
      }
      std::printf("\n");
    }
    std::printf("| session time | min |");
    for (const auto& m : methods) std::printf(" %.0f |", col[m].session_s / 60.0);
    std::printf("\n");
  }
  return 0;
}
