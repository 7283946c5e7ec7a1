// Small simulated flights for unit tests (link orthofuse_testing_sim).
//
//   sim::SimulatedFlight s = testing::SmallFlight(sim::SceneKind::kRoad, /*seed=*/3, /*frames=*/6);
//   cv::Mat img = sim::RenderFrame(s, 0);               // 320x180 BGR
//   std::string dir = testing::WriteSmallFlight(s, "ekf"); // dir/flight, dir/truth
//
// Frames are 320x180 by default: the focal length scales with the width, so
// the footprint (~67 x 38 m at 50 m AGL) and the whole flight geometry are
// those of the full-size 1920x1080 flight; only the GSD is coarser (~21 cm).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "orthofuse/sim/simulator.h"

namespace orthofuse {
namespace testing {

struct SmallFlightSpec {
  sim::SceneKind scene = sim::SceneKind::kRoad;
  uint64_t seed = 1;
  int frames = 8;
  int strips = 1;             // frames are spread over this many strips
  int width = 320;            // pixels
  int height = 180;           // pixels
  sim::GnssMode gnss = sim::GnssMode::kRtk;
  bool radar = true;
  bool heading = true;
  bool imu_noise = true;
  double rtk_float_s = 0.0;     // s; off by default (short flights), see SimOptions
  double gnss_dropout_s = 0.0;  // s; off by default
  int radar_points_per_scan = 250;
};

// The SimOptions of a spec (for tests that tweak more fields).
sim::SimOptions SmallFlightOptions(const SmallFlightSpec& spec);
sim::SimulatedFlight SmallFlight(const SmallFlightSpec& spec);
sim::SimulatedFlight SmallFlight(sim::SceneKind scene, uint64_t seed, int frames = 8, int width = 320,
                                 int height = 180);

// All frames rendered (frame i = RenderFrame(s, i)).
std::vector<cv::Mat> RenderFrames(const sim::SimulatedFlight& s);

// Writes the flight with WriteSimulation into a fresh temp dir (MakeTempDir)
// and returns that dir (flight in dir/flight, truth in dir/truth).
std::string WriteSmallFlight(const sim::SimulatedFlight& s, const std::string& tag);

}  // namespace testing
}  // namespace orthofuse
