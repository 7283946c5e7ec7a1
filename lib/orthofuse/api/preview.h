// Internal: the streaming preview ortho (a quick look at the frames so far).
#pragma once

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
PreviewReport BuildPreview(Flight flight, const StreamConfig& config, const std::string& out_tif);

}  // namespace api
}  // namespace orthofuse
