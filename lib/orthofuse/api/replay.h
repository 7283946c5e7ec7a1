// Replays a recorded flight into a running stream (orthofuse::Pipeline::
// Start already called): every IMU, GNSS and radar sample and every frame
// pushed in time order, as a live system would deliver them. For the
// streaming tests and tools/bench/api_stream_bench. Not part of the public
// header set (it takes the library's Flight).
#pragma once

#include <functional>

#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace api {

struct ReplayOptions {
  // Playback speed: 1 = real time (sleeps between samples), 10 = ten times
  // faster; 0 = as fast as possible (no sleeps).
  double speed = 0;
  // Called after each frame is pushed (frame index, 0-based); may block to
  // pace the producer (tests wait for previews there).
  std::function<void(size_t frame)> after_frame;
};

// Pushes `flight` (frames by path: flight.cam.FramePath(i)). Frames are
// pushed with their data.csv stamps (t_ns - time_offset_ns). Rethrows the
// first error of a push.
void ReplayFlight(const Flight& flight, Pipeline& pipeline, const ReplayOptions& options = {});

}  // namespace api
}  // namespace orthofuse
