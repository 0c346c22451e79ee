#pragma once
/// @file statistics.hpp
/// The incomplete gamma function and the chi-square tail, shared by every
/// estimator's model check and by the Allan confidence intervals.

namespace strapcal {

/// Regularized lower incomplete gamma P(a, x) = gamma(a, x)/Gamma(a) (1), a > 0, x >= 0;
/// NaN outside. Series for x < a + 1, Lentz continued fraction above.
double RegularizedGammaP(double a, double x);
/// Upper Q(a, x) = 1 - P(a, x), computed without cancellation on its own side.
double RegularizedGammaQ(double a, double x);
/// P(X > chi2) for a chi-square variable with `dof` degrees of freedom (1); 1 when dof <= 0.
double Chi2PValue(double chi2, int dof);

}  // namespace strapcal
