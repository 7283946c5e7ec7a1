// RenderFrame: implemented in the next step.
#include "orthofuse/sim/simulator.h"

#include <stdexcept>

namespace orthofuse {
namespace sim {

cv::Mat RenderFrame(const SimulatedFlight& sim, size_t i) {
  (void)sim;
  (void)i;
  throw std::logic_error("RenderFrame: not implemented yet");
}

}  // namespace sim
}  // namespace orthofuse
