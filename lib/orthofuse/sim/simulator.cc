// Simulate(): options, the flight plan, sensors and truth.
#include "orthofuse/sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "orthofuse/sim/random.h"
#include "orthofuse/sim/sensors.h"
#include "orthofuse/sim/trajectory.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace sim {

const char* SceneKindName(SceneKind kind) {
  switch (kind) {
    case SceneKind::kRoad: return "road";
    case SceneKind::kHill: return "hill";
    case SceneKind::kFlat: return "flat";
  }
  return "unknown";
}

bool ParseSceneKind(const std::string& name, SceneKind* kind) {
  for (SceneKind k : {SceneKind::kRoad, SceneKind::kHill, SceneKind::kFlat}) {
    if (name == SceneKindName(k)) {
      *kind = k;
      return true;
    }
  }
  return false;
}

std::string SimOptions::Validate() const {
  std::ostringstream e;
  auto in = [](double v, double lo, double hi) { return std::isfinite(v) && v >= lo && v <= hi; };
  if (num_frames < 1 || num_frames > 200000) e << "num_frames must be in [1, 200000] (got " << num_frames << ")";
  else if (width < 16 || width > 8192) e << "width must be in [16, 8192] px (got " << width << ")";
  else if (height < 16 || height > 8192) e << "height must be in [16, 8192] px (got " << height << ")";
  else if (!in(speed_mps, 1.0, 30.0)) e << "speed_mps must be in [1, 30] m/s (got " << speed_mps << ")";
  else if (!in(agl_m, 10.0, 300.0)) e << "agl_m must be in [10, 300] m (got " << agl_m << ")";
  else if (!in(trigger_distance_m, 0.5, 200.0)) {
    e << "trigger_distance_m must be in [0.5, 200] m (got " << trigger_distance_m << ")";
  } else if (!in(imu_rate_hz, 50.0, 2000.0)) {
    e << "imu_rate_hz must be in [50, 2000] Hz (got " << imu_rate_hz << ")";
  } else if (!in(gnss_rate_hz, 1.0, 50.0)) {
    e << "gnss_rate_hz must be in [1, 50] Hz (got " << gnss_rate_hz << ")";
  } else if (!in(radar_rate_hz, 1.0, 100.0)) {
    e << "radar_rate_hz must be in [1, 100] Hz (got " << radar_rate_hz << ")";
  } else if (radar_points_per_scan < 1 || radar_points_per_scan > 5000) {
    e << "radar_points_per_scan must be in [1, 5000] (got " << radar_points_per_scan << ")";
  } else if (!in(jpeg_quality, 1.0, 100.0)) {
    e << "jpeg_quality must be in [1, 100] (got " << jpeg_quality << ")";
  } else if (!in(origin.lat_deg, -80.0, 84.0) || !in(origin.lon_deg, -180.0, 180.0) ||
             !in(origin.height_m, -1000.0, 10000.0)) {
    e << "origin must be a finite WGS84 position with latitude in [-80, 84] deg (UTM)";
  } else if (frames_per_strip < 0) {
    e << "frames_per_strip must be >= 0 (got " << frames_per_strip << ")";
  } else if (!in(side_overlap, 0.0, 0.9)) {
    e << "side_overlap must be in [0, 0.9] (got " << side_overlap << ")";
  } else if (!in(rtk_float_s, 0.0, 600.0)) {
    e << "rtk_float_s must be in [0, 600] s (got " << rtk_float_s << ")";
  } else if (!in(gnss_dropout_s, 0.0, 600.0)) {
    e << "gnss_dropout_s must be in [0, 600] s (got " << gnss_dropout_s << ")";
  }
  return e.str();
}

Rigid3d Truth::WorldFromBodyAt(int64_t t_ns) const {
  ORTHOFUSE_CHECK(!body_t_ns.empty(), "empty truth");
  if (t_ns <= body_t_ns.front()) return world_from_body.front();
  if (t_ns >= body_t_ns.back()) return world_from_body.back();
  const size_t i = static_cast<size_t>(std::upper_bound(body_t_ns.begin(), body_t_ns.end(), t_ns) - body_t_ns.begin());
  const double alpha =
      static_cast<double>(t_ns - body_t_ns[i - 1]) / static_cast<double>(body_t_ns[i] - body_t_ns[i - 1]);
  return Interpolate(world_from_body[i - 1], world_from_body[i], alpha);
}

double Truth::GridHeightAt(double x, double y) const {
  if (grid_cols < 2 || grid_rows < 2) return std::nan("");
  const double fx = (x - grid_x0_m) / grid_cell_m, fy = (y - grid_y0_m) / grid_cell_m;
  if (!(fx >= 0 && fy >= 0 && fx <= grid_cols - 1 && fy <= grid_rows - 1)) return std::nan("");
  const int c = std::min(static_cast<int>(fx), grid_cols - 2), r = std::min(static_cast<int>(fy), grid_rows - 2);
  const double ax = fx - c, ay = fy - r;
  auto h = [&](int rr, int cc) { return static_cast<double>(grid_height_m[static_cast<size_t>(rr) * grid_cols + cc]); };
  return (1 - ay) * ((1 - ax) * h(r, c) + ax * h(r, c + 1)) + ay * ((1 - ax) * h(r + 1, c) + ax * h(r + 1, c + 1));
}

SimulatedFlight Simulate(const SimOptions& options) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("SimOptions: " + problem);
  SimulatedFlight sim;
  sim.options = options;
  auto scene = std::make_shared<Scene>(options.scene, options.seed);
  sim.scene = scene;
  const internal::FlightPlan plan = internal::PlanFlight(options, *scene);

  Flight& f = sim.flight;
  f.name = std::string("sim_") + SceneKindName(options.scene) + "_seed" + std::to_string(options.seed);
  f.root = "";
  f.origin_hint = options.origin;
  {
    std::ostringstream notes;
    notes << "synthetic flight (orthofuse simulate): scene " << SceneKindName(options.scene) << ", seed "
          << options.seed << ", " << options.num_frames << " frames, " << plan.num_strips << " strips, GNSS "
          << (options.gnss == GnssMode::kRtk ? "rtk" : "single") << (options.heading ? "" : ", no heading")
          << (options.radar ? "" : ", no radar");
    f.notes = notes.str();
  }

  // Camera.
  Truth& truth = sim.truth;
  f.cam.model = internal::SimCamera(options);
  f.cam.body_from_cam = internal::SimBodyFromCam();
  f.cam.rate_hz = options.speed_mps / options.trigger_distance_m;
  f.cam.time_offset_ns = 0;
  internal::Rng exposure_rng(internal::SubSeed(options.seed, internal::kStreamRender));
  double exposure_state = 0;
  for (size_t i = 0; i < plan.frame_t_ns.size(); ++i) {
    CameraFrame frame;
    frame.t_ns = plan.frame_t_ns[i];
    char name[32];
    std::snprintf(name, sizeof(name), "%06zu.jpg", i);
    frame.filename = name;
    f.cam.frames.push_back(frame);
    const internal::BodyState s = plan.trajectory.At(internal::SecondsOf(frame.t_ns));
    truth.frame_t_ns.push_back(frame.t_ns);
    truth.world_from_cam.push_back(s.WorldFromBody() * f.cam.body_from_cam);
    truth.frame_strip.push_back(plan.frame_strip[i]);
    // Auto-exposure: AR(1), sigma ~8 %, clamped to +-15 %.
    exposure_state = 0.6 * exposure_state + 0.8 * exposure_rng.Normal(0.08);
    truth.frame_exposure_gain.push_back(1.0 + std::clamp(exposure_state, -0.15, 0.15));
  }

  internal::SimulateImu(options, plan, &f, &truth);
  internal::SimulateGnss(options, plan, &f, &truth);
  if (options.radar) {
    internal::SimulateRadar(options, plan, *scene, &f, &truth);
  } else {
    f.radar.reset();
  }

  // Bare-earth grid over the flown area plus the footprint and a margin.
  double xmin = 1e300, xmax = -1e300, ymin = 1e300, ymax = -1e300;
  for (const Rigid3d& p : truth.world_from_body) {
    xmin = std::min(xmin, p.translation.x());
    xmax = std::max(xmax, p.translation.x());
    ymin = std::min(ymin, p.translation.y());
    ymax = std::max(ymax, p.translation.y());
  }
  const double margin = 0.6 * std::hypot(plan.footprint_width_m, plan.footprint_height_m) + 20.0;
  truth.grid_cell_m = 1.0;
  truth.grid_x0_m = std::floor(xmin - margin) + 0.5;
  truth.grid_y0_m = std::floor(ymin - margin) + 0.5;
  truth.grid_cols = static_cast<int>(std::ceil(xmax + margin - truth.grid_x0_m)) + 1;
  truth.grid_rows = static_cast<int>(std::ceil(ymax + margin - truth.grid_y0_m)) + 1;
  truth.grid_height_m.resize(static_cast<size_t>(truth.grid_cols) * truth.grid_rows);
#pragma omp parallel for schedule(static)
  for (int r = 0; r < truth.grid_rows; ++r) {
    for (int c = 0; c < truth.grid_cols; ++c) {
      truth.grid_height_m[static_cast<size_t>(r) * truth.grid_cols + c] = static_cast<float>(
          scene->GroundHeight(truth.grid_x0_m + c * truth.grid_cell_m, truth.grid_y0_m + r * truth.grid_cell_m));
    }
  }
  return sim;
}

}  // namespace sim
}  // namespace orthofuse
