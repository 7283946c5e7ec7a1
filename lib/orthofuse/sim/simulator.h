// Synthetic survey flights with ground truth (no public dataset has 4D radar,
// so every accuracy test rests on this generator).
//
// A scene is a smooth terrain with a procedural low-texture farmland texture
// (parcels with faint crop rows, roads, trees, a few buildings). A multirotor
// flies lawnmower strips at ~10 m/s, terrain-following ~40-60 m AGL, with a
// nadir 1920x1080 camera (radial-tangential distortion) triggered about every
// 8 m, a 200 Hz IMU with noise and biases, 10 Hz GNSS (RTK with a float
// stretch and a dropout, or single point with metre-level correlated error)
// with dual-antenna heading, and a 20 Hz downward 4D radar with range/angle
// noise, vegetation returns, clutter and multipath.
//
// Everything is deterministic for (options, seed).
//
//   sim::SimOptions opt;  opt.scene = sim::SceneKind::kRoad;  opt.seed = 7;
//   sim::SimulatedFlight s = sim::Simulate(opt);        // sensors + truth, no pixels
//   cv::Mat img = sim::RenderFrame(s, 0);              // 8-bit BGR, on demand
//   sim::WriteSimulation(s, "/tmp/out");               // out/flight, out/truth
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace sim {

enum class SceneKind { kRoad, kHill, kFlat };
enum class GnssMode { kRtk, kSingle };

const char* SceneKindName(SceneKind kind);
bool ParseSceneKind(const std::string& name, SceneKind* kind);

struct SimOptions {
  SceneKind scene = SceneKind::kRoad;
  uint64_t seed = 1;
  int num_frames = 84;          // camera frames; the flight length follows
  int width = 1920;             // pixels; the focal length scales with it so the
  int height = 1080;            //   footprint stays the same at any resolution
  GnssMode gnss = GnssMode::kRtk;
  bool radar = true;            // write radar0
  bool heading = true;          // dual-antenna heading in gnss0
  double speed_mps = 10.0;
  double agl_m = 50.0;          // nominal height above ground
  double trigger_distance_m = 8.0;
  double imu_rate_hz = 200.0;
  double gnss_rate_hz = 10.0;
  double radar_rate_hz = 20.0;
  int radar_points_per_scan = 250;
  double jpeg_quality = 92;     // 0..100
  GeodeticPoint origin{45.0500, 7.6000, 260.0};  // world origin; ellipsoidal height

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

// The scene: analytic terrain and texture, deterministic from (kind, seed).
// Coordinates are world ENU metres.
class Scene {
 public:
  Scene(SceneKind kind, uint64_t seed);
  ~Scene();
  Scene(const Scene&);
  Scene& operator=(const Scene&);

  SceneKind kind() const;
  uint64_t seed() const;
  // Ground (bare earth) height above the origin's ellipsoidal height, m.
  double GroundHeight(double x, double y) const;
  // Height of the tallest surface (tree canopy, roof) or ground, m.
  double SurfaceHeight(double x, double y) const;
  // Linear RGB albedo in [0, 1] at (x, y), prefiltered for a sampling
  // footprint of `footprint_m` (anti-aliasing).
  Eigen::Vector3f Albedo(double x, double y, double footprint_m) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Ground truth of a simulated flight.
struct Truth {
  // Per camera frame (same order as flight.cam.frames).
  std::vector<int64_t> frame_t_ns;
  std::vector<Rigid3d> world_from_cam;
  // Body state at every IMU sample time.
  std::vector<int64_t> body_t_ns;
  std::vector<Rigid3d> world_from_body;
  std::vector<Eigen::Vector3d> velocity_in_world;  // m/s
  std::vector<Eigen::Vector3d> gyro_bias;          // rad/s, at body_t_ns
  std::vector<Eigen::Vector3d> accel_bias;         // m/s^2, at body_t_ns
  // Bare-earth terrain on a regular ENU grid covering the flight.
  double grid_x0_m = 0, grid_y0_m = 0;  // centre of cell (0, 0)
  double grid_cell_m = 1.0;
  int grid_cols = 0, grid_rows = 0;
  std::vector<float> grid_height_m;     // row-major, row r is y0 + r * cell

  // Interpolated truth body pose (linear / slerp between IMU samples).
  Rigid3d WorldFromBodyAt(int64_t t_ns) const;
};

struct SimulatedFlight {
  SimOptions options;
  Flight flight;  // in-memory: flight.root == "", frame pixels from RenderFrame
  Truth truth;
  std::shared_ptr<const Scene> scene;
};

// Generates sensors and truth (no rendering). Throws OptionsError on bad options.
SimulatedFlight Simulate(const SimOptions& options);

// Renders frame i as the camera sees it (distortion, exposure, vignetting,
// noise), 8-bit BGR, options.width x options.height. Thread-safe.
cv::Mat RenderFrame(const SimulatedFlight& sim, size_t i);

// Writes out_dir/flight (input format, JPEG frames rendered on all cores)
// and out_dir/truth (camera_poses.txt, body_states.csv, terrain.asc,
// scene.yaml). Files are written atomically.
void WriteSimulation(const SimulatedFlight& sim, const std::string& out_dir);

// Reads out_dir/truth back (scene.yaml, camera_poses.txt, body_states.csv,
// terrain.asc) and rebuilds the Scene from its kind and seed.
struct LoadedTruth {
  SimOptions options;
  Truth truth;
  std::shared_ptr<const Scene> scene;
};
LoadedTruth LoadTruth(const std::string& truth_dir);

}  // namespace sim
}  // namespace orthofuse
