#pragma once
// Shared by the systematic study programs and tests/systematic_test.cpp: a
// simulated session in memory, its truth in the terms' units, and a Monte
// Carlo accumulator of errors against the reported 1-sigma.
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "strapcal/simulator.hpp"
#include "strapcal/systematic.hpp"
#include "strapcal/units.hpp"

namespace strapcal::sys_study {

struct SimRun {
  Recording rec;
  Session session;
  SimulationTruth truth;
  ImuPreset imu;
};

/// Simulates `procedure` with IMU preset `imu` (unit drawn from `seed`) at 43.88 deg.
/// `lever_arms_m`: the inner lever arms simulated (SimulationOptions::accel_lever_arms_m; m).
inline SimRun Simulated(const std::string& imu, const std::string& procedure, std::uint64_t seed, SampleOutput output,
                        double rate_hz = 200, const Eigen::Matrix3d& lever_arms_m = Eigen::Matrix3d::Zero()) {
  SimRun r;
  r.imu = MakeImuPreset(imu, seed);
  const Site site = Site::At(43.88, 220.0);
  SimulationOptions o;
  o.seed = seed;
  o.rate_hz = rate_hz;
  o.output = output;
  o.accel_lever_arms_m = lever_arms_m;
  r.session = Simulate(r.imu, ProcedurePreset(procedure, site.latitude_deg), site, o,
                       [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                         r.rec.t.push_back(t);
                         r.rec.gyro.push_back(g);
                         r.rec.accel.push_back(a);
                       },
                       &r.truth);
  return r;
}

/// The simulator's truth in the units of the result's terms: session biases
/// (B/K), scale factors relative to the prior's, misalignments and K2, in the
/// result's frame (SystematicFrameEquivalent).
inline std::map<std::string, double> TruthTerms(const SystematicResult& res, const SimulationTruth& truth) {
  ImuModel t = truth.imu;
  t.gyro.bias = truth.gyro_session_bias;
  t.accel.bias = truth.accel_session_bias;
  t = SystematicFrameEquivalent(t, res.frame);
  std::map<std::string, double> out;
  const std::string xyz = "xyz";
  for (const auto& term : res.terms) {
    const std::string& n = term.name;
    const bool gyro = n.rfind("gyro", 0) == 0;
    const TriadModel& m = gyro ? t.gyro : t.accel;
    const TriadModel& p = gyro ? res.prior.gyro : res.prior.accel;
    const int a = static_cast<int>(xyz.find(n.back()));
    if (n.rfind("accel_lever_arm_", 0) == 0) {  // accelerometer n[16]'s place relative to z's (m)
      const int acc = static_cast<int>(xyz.find(n[16]));
      out[n] = truth.accel_lever_arms_m(a, acc) - truth.accel_lever_arms_m(a, 2);
    } else if (n.find("bias") != std::string::npos) out[n] = m.bias(a) / m.scale_factor(a);
    else if (n.find("scale_factor") != std::string::npos) out[n] = m.scale_factor(a) / p.scale_factor(a) - 1.0;
    else if (n.find("misalignment") != std::string::npos) out[n] = m.misalignment(xyz.find(n[n.size() - 2]), a);
    else if (n.find("second_order") != std::string::npos) out[n] = m.second_order(a);
  }
  return out;
}

/// Errors against the reported 1-sigma, per term, over trials.
struct MonteCarlo {
  std::vector<std::string> names;
  std::vector<double> sum_e2, sum_s2, max_z;
  int trials = 0;
  double worst_z = 0;
  int beyond = 0;  // |z| above the bound given to Add
  void Add(const SystematicResult& res, const std::map<std::string, double>& truth, double bound) {
    if (names.empty()) {
      for (const auto& t : res.terms) names.push_back(t.name);
      sum_e2.assign(names.size(), 0.0);
      sum_s2.assign(names.size(), 0.0);
      max_z.assign(names.size(), 0.0);
    }
    for (std::size_t i = 0; i < res.terms.size(); ++i) {
      const double e = res.terms[i].value - truth.at(res.terms[i].name);
      const double z = e / res.terms[i].sd;
      sum_e2[i] += e * e;
      sum_s2[i] += res.terms[i].sd * res.terms[i].sd;
      max_z[i] = std::max(max_z[i], std::abs(z));
      worst_z = std::max(worst_z, std::abs(z));
      if (std::abs(z) > bound) ++beyond;
    }
    ++trials;
  }
  /// rms error / rms reported sigma of term i.
  double Ratio(std::size_t i) const { return std::sqrt(sum_e2[i] / sum_s2[i]); }
  double RmsSd(std::size_t i) const { return std::sqrt(sum_s2[i] / trials); }
  double RmsErr(std::size_t i) const { return std::sqrt(sum_e2[i] / trials); }
};

/// Engineering unit of a term: (scale from the term's unit, name).
inline std::pair<double, const char*> Eng(const std::string& name) {
  if (name.rfind("gyro_bias", 0) == 0) return {1.0 / units::kDegPerHour, "deg/h"};
  if (name.rfind("accel_bias", 0) == 0) return {1.0 / units::kMicroG, "ug"};
  if (name.find("scale_factor") != std::string::npos) return {1e6, "ppm"};
  if (name.find("misalignment") != std::string::npos) return {1.0 / units::kArcsec, "arcsec"};
  if (name.find("lever_arm") != std::string::npos) return {1e3, "mm"};
  return {units::kStandardGravity / 1e-6, "ug/g^2"};
}

/// Two-sided normal quantile bound for `checks` independent checks with a
/// total false-alarm probability `alpha`: P(|z| > bound) = alpha / checks.
inline double BonferroniBound(int checks, double alpha = 1e-3) {
  const double p = alpha / (2.0 * checks);
  // Inverse of the upper normal tail by bisection on erfc.
  double lo = 0, hi = 40;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (0.5 * std::erfc(mid / std::sqrt(2.0)) > p) lo = mid;
    else hi = mid;
  }
  return std::max(3.5, hi);
}

}  // namespace strapcal::sys_study

#include "strapcal/statistics.hpp"

namespace strapcal::sys_study {

/// Quantile of the chi-square distribution: x with P(X <= x) = p (bisection on P(dof/2, x/2)).
inline double Chi2Quantile(double p, double dof) {
  double lo = 0, hi = dof + 20 * std::sqrt(2 * dof) + 100;
  for (int i = 0; i < 300; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (RegularizedGammaP(dof / 2, mid / 2) < p) lo = mid;
    else hi = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace strapcal::sys_study
