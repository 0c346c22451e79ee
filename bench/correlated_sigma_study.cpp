// Monte Carlo of the reported 1σ under correlated position noise (issue 20,
// docs/theory.md §15): simulate a procedure with an IMU preset at a site the
// tests do not use, calibrate each draw with the correlated noise model
// (generalized least squares) and with independent positions (the estimator of
// before), and print rms z = (estimate − session truth)/σ over the scale
// factors and session biases, and the RMS error over the Cramér–Rao bound:
// of the model each run fitted (its bound_sd), and of the TRUE noise model.
//
// The true model's bound: each draw calibrated a third time with the
// simulated unit's own noise figures as the prior and --position-noise prior,
// so that the library's covariance (MeanCovarianceFromSpec, docs/theory.md
// (50)-(53): white noise, bias instability, random walk, positions correlated
// by their times) is that of the process the simulator drew; its bound_sd is
// the Cramér–Rao bound of the true model (evaluated at that run's estimate,
// a σ away from the truth: a relative change of order σ/parameter). Its own
// RMS error over that bound (the "oracle", GLS with the true covariance)
// checks the bound: it must be 1 within the Monte Carlo's spread. Where the
// model leaves out terms (K2 and the misalignment on best6 with m6), that
// oracle's prior also gives the spreads the unit's terms were drawn with, so
// its bound holds them as random effects (docs/theory.md §15.9 (66)); the
// ratio to the bound of the noise alone is printed beside it.
//
//   build/bench/correlated_sigma_study IMU PROCEDURE DWELL_S TRIALS [METHOD] [SENSOR] [MODEL] [RATE_HZ] [NOISE]
//   e.g. build/bench/correlated_sigma_study nav-fog best6 300 200 norm-lm both m6 10 rests
//   NOISE: --position-noise of the GLS run: correlated (default: fitted to the
//   rests, the prior where they do not determine a term), prior or rests.
//   IMU "nav-fog:white": the preset with white noise only (truth and prior), where
//   the positions are independent and both noise models must agree.
//   build/bench/correlated_sigma_study dwell-limits: DwellLimit (docs/theory.md §15.5) of each preset.
//
// The output rate only sets the number of samples: the window means (and so
// every figure here) depend on the noise densities, not on it.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "strapcal/calibrate.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/mean_covariance.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/simulator.hpp"
#include "simulated_session.hpp"

using namespace strapcal;

namespace {

struct Acc {
  double z2 = 0, e2 = 0, b2 = 0, ei2 = 0;  // Σ z², Σ e², Σ bound², Σ e² of the independent estimator
  long n = 0, zi_n = 0;
  double zi2 = 0;
  // Over the bound of the true noise model: Σ e² of GLS, of the independent
  // estimator and of GLS with the true covariance (the oracle); values.
  double et2 = 0, eit2 = 0, eot2 = 0;
  long nt = 0;
  // Σ e² of GLS over the bound of the noise alone (the true figures, no spreads of the unseen terms).
  double etn2 = 0;
  long ntn = 0;
};

// The bound of the parameter named one of `names` (norm: K_x, B_x; known attitude: M_xx, bias_x).
double Bound(const TriadCalibration& c, const std::vector<std::string>& names, double fallback) {
  for (std::size_t k = 0; k < c.parameter_names.size() && static_cast<Eigen::Index>(k) < c.bound_sd.size(); ++k)
    for (const std::string& n : names)
      if (c.parameter_names[k] == n) return c.bound_sd(static_cast<Eigen::Index>(k));
  return fallback;
}

void AddTriad(const TriadCalibration& c, const TriadCalibration& ci, const TriadModel& truth, const Eigen::Vector3d& sb,
              Acc* a) {
  for (int i = 0; i < 3; ++i) {
    const double ek = c.scale_factor(i) - truth.scale_factor(i), eb = c.bias(i) - sb(i);
    const double eki = ci.scale_factor(i) - truth.scale_factor(i), ebi = ci.bias(i) - sb(i);
    a->z2 += std::pow(ek / c.scale_factor_sd(i), 2) + std::pow(eb / c.bias_sd(i), 2);
    a->zi2 += std::pow(eki / ci.scale_factor_sd(i), 2) + std::pow(ebi / ci.bias_sd(i), 2);
    // Relative to the bound, so that axes and parameters of other units pool.
    const double bk = Bound(c, {std::string("K_") + "xyz"[i], std::string("M_") + "xyz"[i] + "xyz"[i]},
                            c.scale_factor_sd(i));
    const double bb = Bound(c, {std::string("B_") + "xyz"[i], std::string("bias_") + "xyz"[i]}, c.bias_sd(i));
    a->e2 += std::pow(ek / bk, 2) + std::pow(eb / bb, 2);
    a->ei2 += std::pow(eki / bk, 2) + std::pow(ebi / bb, 2);
    a->b2 += 2;
    a->n += 2;
  }
}

// The RMS errors of GLS (c), the independent estimator (ci) and the oracle (co)
// over the bound of the true noise model (co's bound_sd).
void AddTrueBound(const TriadCalibration& c, const TriadCalibration& ci, const TriadCalibration& co,
                  const TriadModel& truth, const Eigen::Vector3d& sb, Acc* a) {
  for (int i = 0; i < 3; ++i) {
    const double bk = Bound(co, {std::string("K_") + "xyz"[i], std::string("M_") + "xyz"[i] + "xyz"[i]}, NAN);
    const double bb = Bound(co, {std::string("B_") + "xyz"[i], std::string("bias_") + "xyz"[i]}, NAN);
    for (const auto& [x, sum] : {std::pair{&c, &a->et2}, std::pair{&ci, &a->eit2}, std::pair{&co, &a->eot2}})
      *sum += std::pow((x->scale_factor(i) - truth.scale_factor(i)) / bk, 2) + std::pow((x->bias(i) - sb(i)) / bb, 2);
    a->nt += 2;
  }
}

// GLS's error (c) over the bound of the true noise alone (cn's bound_sd: no unseen terms in it).
void AddNoiseOnlyBound(const TriadCalibration& c, const TriadCalibration& cn, const TriadModel& truth,
                       const Eigen::Vector3d& sb, Acc* a) {
  for (int i = 0; i < 3; ++i) {
    const double bk = Bound(cn, {std::string("K_") + "xyz"[i], std::string("M_") + "xyz"[i] + "xyz"[i]}, NAN);
    const double bb = Bound(cn, {std::string("B_") + "xyz"[i], std::string("bias_") + "xyz"[i]}, NAN);
    a->etn2 += std::pow((c.scale_factor(i) - truth.scale_factor(i)) / bk, 2) + std::pow((c.bias(i) - sb(i)) / bb, 2);
    a->ntn += 2;
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 2 && std::string(argv[1]) == "dwell-limits") {
    for (const std::string& name : ImuPresetNames()) {
      const ImuPreset p = MakeImuPreset(name, 1);
      std::printf("| %s | %.3g | %.3g |\n", name.c_str(), DwellLimit(p.nominal.gyro)(0), DwellLimit(p.nominal.accel)(0));
    }
    return 0;
  }
  if (argc < 5) {
    std::fprintf(stderr, "usage: %s IMU PROCEDURE DWELL_S TRIALS [METHOD] [SENSOR] [MODEL] [RATE_HZ] [NOISE]\n",
                 argv[0]);
    return 2;
  }
  std::string imu_name = argv[1];
  const std::string proc = argv[2];
  const bool white_only = imu_name.size() > 6 && imu_name.substr(imu_name.size() - 6) == ":white";
  if (white_only) imu_name.resize(imu_name.size() - 6);
  const double dwell = std::atof(argv[3]);
  const int trials = std::atoi(argv[4]);
  const std::string method = argc > 5 ? argv[5] : "norm-lm";
  const std::string sensor = argc > 6 ? argv[6] : "both";
  const std::string model = argc > 7 ? argv[7] : "";
  const double rate = argc > 8 ? std::atof(argv[8]) : 10.0;
  const std::string noise = argc > 9 ? argv[9] : "correlated";
  const Site site = Site::At(52.2, 80.0);  // away from the tests' sites
  CalibrateOptions co;
  co.method = ParseMethod(method);
  co.sensor = ParseSensorChoice(sensor);
  co.model = model;
  co.position_noise = ParsePositionNoise(noise);
  CalibrateOptions ci = co;
  ci.position_noise = PositionNoise::kIndependent;
  CalibrateOptions ct = co;  // the oracle: the true figures, the bound of the true model
  ct.position_noise = PositionNoise::kPrior;
  Acc g, a;
  int failed = 0;
  for (int t = 0; t < trials; ++t) {
    const std::uint64_t seed = 1000 + static_cast<std::uint64_t>(t);
    ImuPreset imu = MakeImuPreset(imu_name, seed);
    if (white_only) test::KeepNoiseTerms(&imu, "wq");
    SimulationOptions so;
    so.seed = seed;
    so.rate_hz = rate;
    so.dwell_s = dwell;
    const test::SimulatedSession sim = test::SimulateSession(imu, ProcedurePreset(proc, site.latitude_deg), site, so);
    const Session& session = sim.session;
    const Recording& rec = sim.rec;
    const SimulationTruth& truth = sim.truth;
    const CalibrationResult r = Calibrate(session, rec, co);
    const CalibrationResult ri = Calibrate(session, rec, ci);
    // The oracle's prior: the unit's noise figures, and the spreads its K2 and misalignment were drawn
    // with (the preset's nominal): where the model leaves them out, its bound carries them as random
    // effects of their true spread (docs/theory.md §15.9 (66)); where it fits them, they change nothing.
    Prior oracle{imu.truth.gyro, imu.truth.accel, "truth"};
    for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
      TriadModel& o = s == Sensor::kGyro ? *oracle.gyro : *oracle.accel;
      o.second_order_sd = imu.nominal.triad(s).second_order_sd;
      o.misalignment_sd = imu.nominal.triad(s).misalignment_sd;
    }
    const CalibrationResult rt = Calibrate(session, rec, ct, oracle);
    // The bound of the noise alone (as before stop 28): the true figures without the spreads.
    const CalibrationResult rn = Calibrate(session, rec, ct, Prior{imu.truth.gyro, imu.truth.accel, "truth"});
    if (r.status != CalibrationStatus::kConverged || ri.status != CalibrationStatus::kConverged ||
        rt.status != CalibrationStatus::kConverged || rn.status != CalibrationStatus::kConverged) {
      if (failed++ == 0)
        std::fprintf(stderr, "trial %d: %s | %s | %s\n", t, r.message.c_str(), ri.message.c_str(), rt.message.c_str());
      continue;
    }
    if (t == 0)
      for (const auto* c : {&r.gyro, &r.accel})
        if (*c) std::printf("trial 0 %s noise: %s: %s\n", ToString((*c)->sensor), (*c)->noise_source.c_str(),
                            (*c)->noise_model.c_str());
    // A norm method that fits a misalignment sees the triangular equivalent of the truth; m6 (no
    // misalignment: its E is carried in σ, docs/theory.md §15.9) and known attitude the truth itself.
    const bool norm = IsNormMethod(co.method);
    const ImuModel& tt = truth.imu;
    auto reference = [&](const std::optional<TriadCalibration>& c, const TriadModel& t) {
      return norm && !(c && c->model == "m6") ? TriangularEquivalent(t) : t;
    };
    const TriadModel tg = reference(r.gyro, tt.gyro);
    const TriadModel ta = reference(r.accel, tt.accel);
    if (r.gyro && ri.gyro) AddTriad(*r.gyro, *ri.gyro, tg, truth.gyro_session_bias, &g);
    if (r.accel && ri.accel) AddTriad(*r.accel, *ri.accel, ta, truth.accel_session_bias, &a);
    if (r.gyro && ri.gyro && rt.gyro && rt.gyro->bound_sd.size())
      AddTrueBound(*r.gyro, *ri.gyro, *rt.gyro, tg, truth.gyro_session_bias, &g);
    if (r.accel && ri.accel && rt.accel && rt.accel->bound_sd.size())
      AddTrueBound(*r.accel, *ri.accel, *rt.accel, ta, truth.accel_session_bias, &a);
    if (r.gyro && rn.gyro && rn.gyro->bound_sd.size()) AddNoiseOnlyBound(*r.gyro, *rn.gyro, tg, truth.gyro_session_bias, &g);
    if (r.accel && rn.accel && rn.accel->bound_sd.size())
      AddNoiseOnlyBound(*r.accel, *rn.accel, ta, truth.accel_session_bias, &a);
  }
  auto line = [&](const char* name, const Acc& x) {
    if (x.n == 0) return;
    std::printf("%-5s rms z %.3f (independent %.3f)  rms error / bound %.3f (independent %.3f)  [%ld values]\n", name,
                std::sqrt(x.z2 / x.n), std::sqrt(x.zi2 / x.n), std::sqrt(x.e2 / x.b2), std::sqrt(x.ei2 / x.b2), x.n);
    if (x.nt)
      std::printf("%-5s rms error / TRUE-model bound %.3f (independent %.3f; GLS with the true covariance %.3f)  "
                  "[%ld values]\n", name, std::sqrt(x.et2 / x.nt), std::sqrt(x.eit2 / x.nt), std::sqrt(x.eot2 / x.nt),
                  x.nt);
    if (x.ntn)
      std::printf("%-5s rms error / bound of the true noise alone %.3f (no unseen terms in the bound)\n", name,
                  std::sqrt(x.etn2 / x.ntn));
  };
  // One row of docs/theory.md §15.8's table of the true model's bound.
  auto ratio = [](const Acc& x, double Acc::*sum) {
    return x.nt ? fmt::format("{:.3f}", std::sqrt(x.*sum / x.nt)) : std::string("–");
  };
  std::printf("%s%s %s dwell %g s, %d trials (%d failed), %s, position noise %s, site 52.2 deg\n", imu_name.c_str(),
              white_only ? ":white" : "", proc.c_str(), dwell, trials, failed, method.c_str(), noise.c_str());
  line("gyro", g);
  line("accel", a);
  auto cell = [&](const Acc& x) {
    if (!x.nt) return std::string("–");
    std::string s = fmt::format("{} ({}; {})", ratio(x, &Acc::et2), ratio(x, &Acc::eit2), ratio(x, &Acc::eot2));
    // Where the model leaves out terms the bound carries, the ratio to the noise alone beside it.
    if (x.ntn && std::abs(std::sqrt(x.etn2 / x.ntn) - std::sqrt(x.et2 / x.nt)) > 5e-4)
      s += fmt::format(" [noise alone {:.3f}]", std::sqrt(x.etn2 / x.ntn));
    return s;
  };
  std::printf("| %s%s | %s | %s | %g | %d | %s | %s |\n", imu_name.c_str(), white_only ? ":white" : "", proc.c_str(),
              method.c_str(), dwell, trials - failed, cell(g).c_str(), cell(a).c_str());
  return 0;
}
