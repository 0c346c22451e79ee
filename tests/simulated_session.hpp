#pragma once
// A simulated session in memory: its recording, session and truth, for tests
// and the bench studies that simulate the tests' sessions (bench/
// correlated_sigma_study.cpp, bench/rest_noise_study.cpp). Header-only, no
// GoogleTest.
#include <Eigen/Core>
#include <cstddef>
#include <string>
#include <vector>

#include "strapcal/imu_presets.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/session.hpp"
#include "strapcal/simulator.hpp"

namespace strapcal::test {

struct SimulatedSession {
  Session session;
  Recording rec;  ///< t (s), outputs (counts) as simulated
  SimulationTruth truth;
};

/// `imu` through `procedure` at `site`, into memory.
inline SimulatedSession SimulateSession(const ImuPreset& imu, const Procedure& procedure, const Site& site,
                                        const SimulationOptions& options) {
  SimulatedSession s;
  s.session = Simulate(imu, procedure, site, options,
                       [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                         s.rec.t.push_back(t);
                         s.rec.gyro.push_back(g);
                         s.rec.accel.push_back(a);
                       },
                       &s.truth);
  return s;
}

/// Sets to zero, in the truth and the nominal values of `imu`, each noise term
/// whose letter `terms` leaves out: w white noise, b bias instability, k random
/// walk, q quantization (e.g. "wq": white noise only, the positions independent).
inline void KeepNoiseTerms(ImuPreset* imu, const std::string& terms) {
  const auto keep = [&](char c) { return terms.find(c) != std::string::npos; };
  for (ImuModel* m : {&imu->truth, &imu->nominal})
    for (TriadModel* t : {&m->gyro, &m->accel}) {
      if (!keep('w')) t->white_noise_density.setZero();
      if (!keep('b')) t->bias_instability.setZero();
      if (!keep('k')) t->random_walk.setZero();
      if (!keep('q')) t->quantization_counts.setZero();
    }
}

/// The error of each position mean of `sensor` relative to the session bias
/// (counts), 3 x P: the mean less the noise-free output of the true attitude
/// at `site` and less the true bias, plus the session bias. It is what the
/// covariance of the position means describes (docs/theory.md §15).
inline Eigen::MatrixXd PositionMeanErrors(const std::vector<PositionMean>& means, const SimulationTruth& truth,
                                          const Site& site, Sensor sensor) {
  const bool gyro = sensor == Sensor::kGyro;
  const TriadModel& tm = gyro ? truth.imu.gyro : truth.imu.accel;
  const Eigen::Vector3d sb = gyro ? truth.gyro_session_bias : truth.accel_session_bias;
  Eigen::MatrixXd err(3, static_cast<Eigen::Index>(means.size()));
  for (std::size_t p = 0; p < means.size(); ++p) {
    std::size_t step = 0;
    while (step < truth.labels.size() && truth.labels[step] != means[p].label) ++step;
    const Eigen::Matrix3d cbn = truth.c_b_n_true[step];
    const Eigen::Vector3d w_b = cbn.transpose() * site.EarthRateEnu(), f_b = cbn.transpose() * site.SpecificForceEnu();
    const Eigen::Vector3d exact = (gyro ? tm.Output(w_b, f_b) : tm.Output(f_b, Eigen::Vector3d::Zero())) - tm.bias + sb;
    err.col(static_cast<Eigen::Index>(p)) = (gyro ? means[p].gyro : means[p].accel) - exact;
  }
  return err;
}

}  // namespace strapcal::test
