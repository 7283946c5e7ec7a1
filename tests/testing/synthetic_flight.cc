#include "testing/synthetic_flight.h"

#include <algorithm>

#include "testing/pose_matchers.h"

namespace orthofuse {
namespace testing {

sim::SimOptions SmallFlightOptions(const SmallFlightSpec& spec) {
  sim::SimOptions o;
  o.scene = spec.scene;
  o.seed = spec.seed;
  o.num_frames = spec.frames;
  o.frames_per_strip = (spec.frames + std::max(spec.strips, 1) - 1) / std::max(spec.strips, 1);
  o.width = spec.width;
  o.height = spec.height;
  o.gnss = spec.gnss;
  o.radar = spec.radar;
  o.heading = spec.heading;
  o.imu_noise = spec.imu_noise;
  o.rtk_float_s = spec.rtk_float_s;
  o.gnss_dropout_s = spec.gnss_dropout_s;
  o.radar_points_per_scan = spec.radar_points_per_scan;
  return o;
}

sim::SimulatedFlight SmallFlight(const SmallFlightSpec& spec) { return sim::Simulate(SmallFlightOptions(spec)); }

sim::SimulatedFlight SmallFlight(sim::SceneKind scene, uint64_t seed, int frames, int width, int height) {
  SmallFlightSpec spec;
  spec.scene = scene;
  spec.seed = seed;
  spec.frames = frames;
  spec.width = width;
  spec.height = height;
  return SmallFlight(spec);
}

std::vector<cv::Mat> RenderFrames(const sim::SimulatedFlight& s) {
  std::vector<cv::Mat> frames;
  for (size_t i = 0; i < s.truth.world_from_cam.size(); ++i) frames.push_back(sim::RenderFrame(s, i));
  return frames;
}

std::string WriteSmallFlight(const sim::SimulatedFlight& s, const std::string& tag) {
  const std::string dir = MakeTempDir(tag);
  sim::WriteSimulation(s, dir);
  return dir;
}

}  // namespace testing
}  // namespace orthofuse
