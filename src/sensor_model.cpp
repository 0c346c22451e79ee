#include "strapcal/sensor_model.hpp"

#include <Eigen/Dense>

namespace strapcal {

const char* ToString(Sensor s) { return s == Sensor::kGyro ? "gyro" : "accel"; }
const char* InputUnit(Sensor s) { return s == Sensor::kGyro ? "rad/s" : "m/s^2"; }

Eigen::Vector3d TriadModel::Output(const Eigen::Vector3d& u, const Eigen::Vector3d& f) const {
  const Eigen::Vector3d sensed = (Eigen::Matrix3d::Identity() + misalignment) * u +
                                 second_order.cwiseProduct(u.cwiseProduct(u)) + g_sensitivity * f;
  return scale_factor.cwiseProduct(sensed) + bias;
}

Eigen::Vector3d TriadModel::Input(const Eigen::Vector3d& y) const {
  return (Eigen::Matrix3d::Identity() + misalignment)
      .partialPivLu()
      .solve((y - bias).cwiseQuotient(scale_factor));
}

TriadModel TriangularEquivalent(const TriadModel& m) {
  // M maps counts to input: u = M (y - B). Write M = Q R (R upper triangular),
  // with the signs of R's diagonal those of 1/K, so Q is a proper rotation.
  const Eigen::Matrix3d M =
      (Eigen::Matrix3d::Identity() + m.misalignment).inverse() * m.scale_factor.cwiseInverse().asDiagonal();
  Eigen::HouseholderQR<Eigen::Matrix3d> qr(M);
  Eigen::Matrix3d R = qr.matrixQR().triangularView<Eigen::Upper>();
  for (int i = 0; i < 3; ++i) {
    const double want = m.scale_factor(i) > 0 ? 1.0 : -1.0;
    if (R(i, i) * want < 0) R.row(i) *= -1.0;
  }
  TriadModel out = m;
  const Eigen::Vector3d s = R.diagonal();             // 1/K'
  const Eigen::Matrix3d T = R * s.cwiseInverse().asDiagonal();  // unit upper triangular
  out.scale_factor = s.cwiseInverse();
  out.misalignment = T.inverse() - Eigen::Matrix3d::Identity();
  for (int i = 0; i < 3; ++i) out.misalignment(i, i) = 0.0;
  return out;
}

}  // namespace strapcal
