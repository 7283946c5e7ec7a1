// A small rendered simulated flight shared by the ortho tests: 480x270
// frames (GSD ~14 cm), two strips of 8, truth poses and the truth terrain,
// frames rendered once per test process (~1-2 s) and served from memory.
#pragma once

#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/ortho/opencv_frames.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace testing {

struct SmallFlight {
  sim::SimulatedFlight sim;
  std::vector<cv::Mat> frames;  // rendered, BGR
  terrain::Terrain truth_terrain;
  LocalFrame frame{GeodeticPoint{}};

  ortho::FrameSource Source() const {
    ortho::FrameSource s;
    s.num_frames = frames.size();
    s.load = [this](size_t i) { return ortho::FrameImageFromMat(frames.at(i)); };
    return s;
  }
};

// Terrain from the simulator's truth grid.
inline terrain::Terrain TruthTerrain(const sim::Truth& t) {
  terrain::GridGeometry g;
  g.x0_m = t.grid_x0_m;
  g.y0_m = t.grid_y0_m;
  g.cell_m = t.grid_cell_m;
  g.cols = t.grid_cols;
  g.rows = t.grid_rows;
  return terrain::Terrain(g, t.grid_height_m);
}

// Built once per process (rendering is the slow part).
inline const SmallFlight& GetSmallFlight() {
  static const std::unique_ptr<SmallFlight> flight = [] {
    auto f = std::make_unique<SmallFlight>();
    sim::SimOptions o;
    o.scene = sim::SceneKind::kRoad;
    o.seed = 3;
    o.width = 480;
    o.height = 270;
    o.num_frames = 16;
    o.frames_per_strip = 8;
    o.radar = false;
    f->sim = sim::Simulate(o);
    f->frames.resize(f->sim.truth.world_from_cam.size());
    for (size_t i = 0; i < f->frames.size(); ++i) f->frames[i] = sim::RenderFrame(f->sim, i);
    f->truth_terrain = TruthTerrain(f->sim.truth);
    f->frame = LocalFrame(o.origin);
    return f;
  }();
  return *flight;
}

}  // namespace testing
}  // namespace orthofuse
