#include <cmath>
#include <cstdio>

#include "strapcal/earth.hpp"

int main() {
  const double g = strapcal::NormalGravity(45.0, 0.0);
  std::printf("normal gravity at 45 deg: %.6f m/s^2\n", g);
  return std::abs(g - 9.806198) < 1e-6 ? 0 : 1;
}
