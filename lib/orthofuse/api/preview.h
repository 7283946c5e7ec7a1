// Internal: the streaming preview ortho (a quick look at the frames so far).
#pragma once

#include <atomic>
#include <stdexcept>
#include <string>

#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace api {

struct PreviewReport {
  int frames_used = 0;        // frames with a fused prior pose
  int reduction = 1;          // frames decoded at 1/reduction of their size
  std::string terrain;        // "radar (N returns)" or "plane ..."
  int width = 0, height = 0;  // px
  double wall_s = 0;
};

// Fuses the samples of `flight` (frames after the last IMU sample left out),
// builds the radar DTM of the scans so far (a plane preview_agl_m below the
// cameras without one), and writes a coarse ortho (config.preview_gsd_m, no
// illumination solve, frames decoded reduced) to out_tif atomically, on one
// thread. Throws (std::exception) when there is not yet enough data to fuse.
// `cancel` (may be null) is polled between the steps and before every frame
// load; once it is true the build stops within one frame decode by throwing
// PreviewCancelled (out_tif is then left as it was).
struct PreviewCancelled : std::runtime_error {
  PreviewCancelled() : std::runtime_error("preview cancelled") {}
};
PreviewReport BuildPreview(Flight flight, const StreamConfig& config, const std::string& out_tif,
                           const std::atomic<bool>* cancel = nullptr);

}  // namespace api
}  // namespace orthofuse
