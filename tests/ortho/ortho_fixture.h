// A small rendered simulated flight shared by the ortho tests: 480x270
// frames (GSD ~14 cm), two strips of 8, truth poses and the truth terrain.
// The frames are rendered on first use (~1-2 s per test process) and served
// from memory; tests that need only poses and terrain do not render.
#pragma once

#include <memory>
#include <mutex>
#include <opencv2/core.hpp>
#include <vector>

#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/ortho/opencv_frames.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/terrain.h"
#include "testing/truth_terrain.h"

namespace orthofuse {
namespace testing {

class SmallFlight {
 public:
  SmallFlight() {
    sim::SimOptions o;
    o.scene = sim::SceneKind::kRoad;
    o.seed = 3;
    o.width = 480;
    o.height = 270;
    o.num_frames = 16;
    o.frames_per_strip = 8;
    o.radar = false;
    sim = sim::Simulate(o);
    truth_terrain = TruthTerrain(sim.truth);
    frame = LocalFrame(o.origin);
  }

  sim::SimulatedFlight sim;
  terrain::Terrain truth_terrain;
  LocalFrame frame{GeodeticPoint{}};

  size_t num_frames() const { return sim.truth.world_from_cam.size(); }
  // The rendered frames (BGR), rendered once on first call.
  const std::vector<cv::Mat>& Frames() const {
    std::call_once(rendered_, [this] {
      frames_.resize(num_frames());
      for (size_t i = 0; i < frames_.size(); ++i) frames_[i] = sim::RenderFrame(sim, i);
    });
    return frames_;
  }
  ortho::FrameSource Source() const {
    ortho::FrameSource s;
    s.num_frames = num_frames();
    s.load = [this](size_t i) { return ortho::FrameImageFromMat(Frames().at(i)); };
    return s;
  }

 private:
  mutable std::once_flag rendered_;
  mutable std::vector<cv::Mat> frames_;
};

inline const SmallFlight& GetSmallFlight() {
  static const SmallFlight flight;
  return flight;
}

}  // namespace testing
}  // namespace orthofuse
