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
// Conventions (see also sensor/flight.h):
//  - World W: ENU tangent plane at options.origin, metres. Scene heights are
//    world z (ENU up), i.e. relative to the origin's ellipsoidal height (the
//    tangent plane departs from the ellipsoid by d^2 / 2R, ~2 cm at 500 m).
//  - Body B: the IMU, FLU (x forward, y left, z up); a level stationary IMU
//    reads a_z = +9.80665. Attitude world_from_body = Rz(yaw) Ry(pitch) Rx(roll)
//    with yaw the ENU yaw of the body x axis; GNSS heading = 90 deg - yaw.
//  - Camera: OpenCV (x right, y down, z optical axis). Nominal mounting is
//    x_c = -y_B, y_c = -x_B, z_c = -z_B (nadir, image top = flight direction,
//    width across track) times a small (< 1 deg) mounting error, offset a few
//    cm from the IMU; written as T_BS in cam0/sensor.yaml.
//  - Radar: same nominal orientation as the camera (z down along the
//    boresight, x right: azimuth = atan2(x, z) across track over the 120 deg
//    FOV, elevation = atan2(y, z) along track over 60 deg).
//  - GNSS antenna lever arm (-0.05, 0, 0.15) m in B; dual-antenna baseline
//    1 m along body x when heading is enabled.
//
// Scenes: `road` ground heights ~10-18 m above the origin height with a paved
// road along the strips; `hill` ~20-33 m (one large hill); `flat` ~5 m with
// +-0.15 m undulation. Trees and buildings are rendered flat on the ground
// (dark crowns and roofs with cast shadows painted into the texture), but
// they have height for the radar (Scene::SurfaceHeight).
//
// Flight: lawnmower strips along Scene::FieldAzimuthRad(), centred on the
// origin, strip spacing = footprint width * (1 - side_overlap), alternate
// directions joined by slow (5 m/s) semicircular turns. Frames are triggered
// every trigger_distance_m on the strips only. The trajectory is a uniform
// quintic B-spline in position (knots 0.25 s) and in roll/pitch/yaw (knots
// 0.1 s), so velocity, acceleration and body rates are analytic and the IMU
// truth (f = R_wb^T (a_w - g_w), g_w = (0, 0, -9.80665)) is exact. Sensor
// data span [first frame - 2.5 s, last frame + 2.5 s]; the clock starts at
// 1.7e18 ns (Unix time in 2023).
//
// Sensors (sensors.h has the details):
//  - Camera: fx = 1430 px * width / 1920 (3.5 cm GSD at 50 m for 1920 px),
//    principal point ~centre, k1 -0.08, k2 0.02, p1 1e-4, p2 -2e-4.
//  - IMU: the ImuNoise defaults of sensor/flight.h (white noise
//    density * sqrt(rate), bias random walks), initial biases N(0, 0.002
//    rad/s) and N(0, 0.05 m/s^2) per axis; Truth has the bias per sample.
//  - GNSS: RTK fixed ~1 cm horizontal / 2 cm vertical (reported 1.2 / 2.0 cm),
//    a float stretch of rtk_float_s (fix 5, ~15-25 cm, reported 25-40 cm) in
//    strip 0, an outage of gnss_dropout_s (fix 0, NaN rows) in strip 1;
//    single: fix 1, 1.5 m / 2.5 m Gauss-Markov (tau 60 s). Heading ~0.25 deg
//    (reported 0.3 deg). Truth has the true error of every row.
//  - Radar: 20 Hz scans of radar_points_per_scan rays uniform in (azimuth,
//    elevation); ground / tree-crown / roof / crop returns, ~6 % clutter, ~4 %
//    multipath (below the ground), range noise 6 cm, angle noise 0.5 deg,
//    doppler = radial velocity + 5 cm/s noise. Truth labels every point.
// Rendering (RenderFrame): exact rays on an 8 px grid (distortion, terrain
// intersection) interpolated per pixel, Albedo prefiltered by the pixel
// footprint, per-frame exposure gain (+-15 %), vignetting 0.4 + 0.6 cos^4,
// shot + read noise, sRGB, 8 bit. ~0.5 s per 1920x1080 frame on 2 cores.
//
// Unit tests: tests/testing/synthetic_flight.h (testing::SmallFlight) builds
// small flights (320x180 frames, same geometry) in memory.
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
  double speed_mps = 10.0;       // m/s on the strips (turns are flown slower)
  double agl_m = 50.0;          // nominal height above ground, m
  double trigger_distance_m = 8.0;  // m travelled between frames on a strip
  double imu_rate_hz = 200.0;   // Hz
  double gnss_rate_hz = 10.0;   // Hz
  double radar_rate_hz = 20.0;  // Hz
  int radar_points_per_scan = 250;  // rays per scan (a few are lost: out of range / FOV)
  double jpeg_quality = 92;     // 1..100
  GeodeticPoint origin{45.0500, 7.6000, 260.0};  // world origin; ellipsoidal height
  int frames_per_strip = 0;     // 0: scene default (road 42, hill 37, flat 40)
  double side_overlap = 0.65;   // 0..0.9, between neighbouring strips
  double rtk_float_s = 12.0;    // RTK float stretch (fix 5) in the first strip; 0 = none
  double gnss_dropout_s = 3.0;  // GNSS outage (fix 0) in the second (or last) strip; 0 = none
  bool imu_noise = true;        // false: IMU reads the truth exactly (no noise, zero biases)

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

// What a ray hits first (Scene::IntersectSurface).
enum class SurfaceType { kGround = 0, kCanopy = 1, kRoof = 2 };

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
  // Albedo of n points at once: the same values as n Albedo() calls, but
  // trees and buildings are looked up once for the points' bounding box, so
  // it is much faster for points close together (an image tile).
  void AlbedoBatch(const double* x, const double* y, const double* footprint_m, size_t n,
                   Eigen::Vector3f* out) const;
  // Crop canopy height above ground in crop parcels (m), else 0. Not part of
  // SurfaceHeight: the radar sees it as vegetation returns.
  double CropHeight(double x, double y) const;
  // ENU yaw (rad) of the field grid and the road; the strips fly along it.
  double FieldAzimuthRad() const;
  // Intersection of the ray origin + t * dir (dir pointing down, any length)
  // with the bare earth: smallest t > 0, Newton on the smooth heightfield.
  // False if dir is not downward or no intersection within t <= max_t.
  bool IntersectGround(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_t,
                       double* t) const;
  // First intersection with the surface the radar sees: bare earth, tree
  // crowns (ellipsoids: radius 2-4 m, top 5-13 m above ground) and buildings
  // (gable roofs and walls). Crops are not included (see CropHeight).
  bool IntersectSurface(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_t, double* t,
                        SurfaceType* type) const;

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
  // Per frame multiplicative exposure gain (1 = nominal), used by RenderFrame.
  std::vector<double> frame_exposure_gain;
  // Strip index of every frame (strips alternate direction).
  std::vector<int> frame_strip;
  // GNSS degradations ([begin, end) on the common clock; begin == end == 0
  // when absent): RTK float stretch (fix 5) and outage (fix 0).
  int64_t rtk_float_begin_ns = 0, rtk_float_end_ns = 0;
  int64_t gnss_dropout_begin_ns = 0, gnss_dropout_end_ns = 0;
  // Per GNSS sample: true antenna position error of the reported position,
  // ENU m (NaN during the dropout).
  std::vector<Eigen::Vector3d> gnss_error_enu_m;
  // What each radar point is (parallel to flight.radar->points).
  enum class RadarReturn : uint8_t { kGround = 0, kVegetation = 1, kStructure = 2, kClutter = 3, kMultipath = 4 };
  std::vector<RadarReturn> radar_return;

  // Bilinear bare-earth height from the grid (NaN outside it).
  double GridHeightAt(double x, double y) const;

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
