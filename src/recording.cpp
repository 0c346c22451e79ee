#include "strapcal/recording.hpp"

#include <algorithm>

namespace strapcal {

std::size_t Recording::LowerIndex(double t_s) const {
  return static_cast<std::size_t>(std::lower_bound(t.begin(), t.end(), t_s) - t.begin());
}

}  // namespace strapcal
