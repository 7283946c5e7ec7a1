// orthofuse simulate: a synthetic survey flight with ground truth.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <string>

#include "args.h"
#include "commands.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace cli {

int RunSimulate(int argc, char** argv) {
  ArgParser p("orthofuse simulate --out DIR [--scene road|hill|flat] [--seed N] [--frames N] [--width W --height H]\n"
              "                          [--gnss rtk|single] [--no-radar] [--no-heading] [--jpeg-quality Q]",
              "Generates a synthetic flight: DIR/flight/ in the input format (docs/flight_format.md) with\n"
              "rendered JPEG frames, and DIR/truth/ (camera_poses.txt, body_states.csv, terrain.asc,\n"
              "gnss_errors.csv, radar_labels.csv, scene.yaml). Deterministic for a seed.");
  p.Option("--out", "DIR", "output folder (created; existing files are replaced)");
  p.Option("--scene", "NAME", "road (10-18 m terrain, paved road), hill (20-33 m), flat", "road");
  p.Option("--seed", "N", "random seed", "1");
  p.Option("--frames", "N", "number of camera frames (the flight length follows)", "84");
  p.Option("--width", "W", "image width in pixels (the focal length scales with it)", "1920");
  p.Option("--height", "H", "image height in pixels", "1080");
  p.Option("--gnss", "MODE", "rtk (fixed, with a float stretch and a dropout) or single (metre-level)", "rtk");
  p.Flag("--no-radar", "do not write radar0");
  p.Flag("--no-heading", "no dual-antenna heading in gnss0");
  p.Option("--jpeg-quality", "Q", "JPEG quality 1..100", "92");
  p.Option("--frames-per-strip", "N", "frames per strip (0: scene default, road 42, hill 37, flat 40)", "0");
  p.Option("--radar-points", "N", "radar points per scan", "250");
  p.Option("--rtk-float-s", "S", "length of the RTK float stretch (rtk mode; 0 = none)", "12");
  p.Option("--dropout-s", "S", "length of the GNSS outage (0 = none)", "3");
  if (!p.Parse(argc, argv)) return p.exit_code();

  if (!p.Has("--out") || p.Get("--out").empty()) throw UsageError{"--out DIR is required"};
  sim::SimOptions options;
  if (!sim::ParseSceneKind(p.Get("--scene"), &options.scene)) {
    throw UsageError{"option --scene: '" + p.Get("--scene") + "' is not one of road, hill, flat"};
  }
  options.seed = static_cast<uint64_t>(p.GetInt("--seed", 0, INT64_MAX));
  options.num_frames = static_cast<int>(p.GetInt("--frames", 1, 200000));
  options.width = static_cast<int>(p.GetInt("--width", 16, 8192));
  options.height = static_cast<int>(p.GetInt("--height", 16, 8192));
  const std::string gnss = p.Get("--gnss");
  if (gnss == "rtk") {
    options.gnss = sim::GnssMode::kRtk;
  } else if (gnss == "single") {
    options.gnss = sim::GnssMode::kSingle;
  } else {
    throw UsageError{"option --gnss: '" + gnss + "' is not one of rtk, single"};
  }
  options.radar = !p.Has("--no-radar");
  options.heading = !p.Has("--no-heading");
  options.jpeg_quality = p.GetDouble("--jpeg-quality", 1, 100);
  options.frames_per_strip = static_cast<int>(p.GetInt("--frames-per-strip", 0, 200000));
  options.radar_points_per_scan = static_cast<int>(p.GetInt("--radar-points", 1, 100000));
  options.rtk_float_s = p.GetDouble("--rtk-float-s", 0, 600);
  options.gnss_dropout_s = p.GetDouble("--dropout-s", 0, 600);

  const Timer timer;
  const sim::SimulatedFlight s = sim::Simulate(options);
  const double t_sim = timer.ElapsedSeconds();
  sim::WriteSimulation(s, p.Get("--out"));
  const sim::Truth& truth = s.truth;
  const double duration_s = (truth.body_t_ns.back() - truth.body_t_ns.front()) * 1e-9;
  int strips = 0;
  for (int k : truth.frame_strip) strips = std::max(strips, k + 1);
  std::printf("simulate: %s seed %llu: %zu frames %dx%d in %d strips, %.1f s of flight, %zu IMU, %zu GNSS, %zu radar "
              "points -> %s (%.1f s: sensors %.1f s, frames %.1f s)\n",
              sim::SceneKindName(options.scene), static_cast<unsigned long long>(options.seed),
              s.flight.cam.frames.size(), options.width, options.height, strips, duration_s,
              s.flight.imu.samples.size(), s.flight.gnss.samples.size(),
              s.flight.radar ? s.flight.radar->points.size() : size_t{0}, p.Get("--out").c_str(),
              timer.ElapsedSeconds(), t_sim, timer.ElapsedSeconds() - t_sim);
  return kOk;
}

}  // namespace cli
}  // namespace orthofuse
