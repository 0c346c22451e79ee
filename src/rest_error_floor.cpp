// An error per rest beyond its SEM, solved from chi2 (docs/theory.md §15.10).
#include "strapcal/rest_error_floor.hpp"

#include <cmath>
#include <fmt/format.h>
#include <limits>

#include "strapcal/error.hpp"

namespace strapcal {

const char* ToString(ErrorFloorMode m) {
  switch (m) {
    case ErrorFloorMode::kAuto: return "auto";
    case ErrorFloorMode::kOff: return "off";
    case ErrorFloorMode::kGiven: return "given";
  }
  return "?";
}

ErrorFloorMode ParseErrorFloorMode(const std::string& s) {
  for (ErrorFloorMode m : {ErrorFloorMode::kAuto, ErrorFloorMode::kOff, ErrorFloorMode::kGiven})
    if (s == ToString(m)) return m;
  throw UsageError(fmt::format("unknown error-floor mode '{}'; expected auto, off or given", s));
}

std::string ErrorFloorOptions::Validate() const {
  if (!(given >= 0) || !std::isfinite(given))
    return fmt::format("invalid option: error_floor.given = {} (input units); expected >= 0", given);
  if (!(reject_p > 0 && reject_p < 1))
    return fmt::format("invalid option: error_floor.reject_p = {} (1); expected in (0, 1)", reject_p);
  if (max_iterations < 1)
    return fmt::format("invalid option: error_floor.max_iterations = {} (1); expected >= 1", max_iterations);
  return "";
}

namespace {
double Q(const Eigen::VectorXd& r, const Eigen::VectorXd& s, double f2) {
  return (r.array().square() / (s.array().square() + f2)).sum();
}
}  // namespace

double SolveErrorFloor(const Eigen::VectorXd& r, const Eigen::VectorXd& sigma, int dof) {
  if (dof < 1 || r.size() != sigma.size() || r.size() == 0) throw Error("SolveErrorFloor: needs dof >= 1 and one sigma per residual");
  if (Q(r, sigma, 0) <= dof) return 0;
  // Q(f2) falls monotonically from Q(0) > dof to 0: bracket, then bisect on f2.
  double lo = 0, hi = r.squaredNorm() / dof;  // Q(hi) <= sum r²/hi = dof
  for (int i = 0; i < 200 && hi - lo > 1e-15 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (Q(r, sigma, mid) > dof ? lo : hi) = mid;
  }
  return std::sqrt(0.5 * (lo + hi));
}

double ErrorFloorSd(const Eigen::VectorXd& r, const Eigen::VectorXd& sigma, double f, int dof) {
  if (!(f > 0)) return std::numeric_limits<double>::infinity();
  const Eigen::ArrayXd v = sigma.array().square() + f * f;
  const double slope = (r.array().square() / v.square()).sum();  // |dQ/d(f²)|
  return std::sqrt(2.0 * dof) / slope / (2.0 * f);
}

}  // namespace strapcal
