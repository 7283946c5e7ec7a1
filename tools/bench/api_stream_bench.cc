// Streaming latency of the public API: a flight folder replayed into
// orthofuse::Pipeline in (scaled) real time from a producer thread, then
// Finish(). Prints the time from the last pushed frame to Finish() returning
// (wall and process CPU), the previews written during the stream, and a
// batch Run() of the same folder for comparison: the stage breakdown inside
// Finish(), peak RSS of each (VmHWM, reset between them), registered frames,
// ATE against TRUTH/camera_poses.txt when --truth is given, and the orthos'
// size, georeferencing and pixel difference (on an overview of at least
// --compare-px px, default 4096). With provisional passes (--every K, default
// the StreamConfig default; 0 = none; --settle W; --cache / --no-cache; --tol GSD; --gain-tol relative) it
// prints each pass used (wall, CPU, stages, tiles) and how far each frame's
// pose in a pass still was from its final pose, by the number of frames that
// followed it in that pass (the settling of the poses that W is chosen by).
//   api_stream_bench FLIGHT OUT [--speed X] [--preview-every N] [--no-batch] [--truth DIR]
//                    [--every K] [--settle W] [--cache | --no-cache] [--tol GSD] [--gain-tol R] [--compare-px
//                    N]
//                    [--match-only | --pass-sfm] [--reuse-tol PX] [--decode-ahead N]
//                    [--resident-features N] [--resident-radar N] [--resident-pairs N] [--resident-imu S]
//                    [--hold N]
//   (--match-only: passes fuse, build the terrain and match only, the
//   StreamConfig default; --pass-sfm: passes also run the warm-started SfM
//   and the ortho DTM, StreamConfig::provisional_sfm; --decode-ahead:
//   StreamConfig::decode_ahead_frames; --reuse-tol:
//   StreamConfig::match_reuse_tolerance_px; --resident-features:
//   StreamConfig::resident_feature_frames, 0 = all in memory; --resident-radar:
//   StreamConfig::resident_radar_scans, 0 = all in memory; --resident-pairs:
//   StreamConfig::resident_pair_frames, 0 = all in memory; --resident-imu:
//   StreamConfig::resident_imu_seconds, 0 = all in memory and the passes /
//   previews fuse all samples; --hold: StreamConfig::hold_fixed_recent_frames,
//   the bounded Finish, with --pass-sfm)
//   (--speed 1 = real time, 0 = as fast as possible; default 4)
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <map>
#include <string>
#include <thread>

#include "orthofuse/api/convert.h"
#include "orthofuse/api/replay.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/tum.h"
#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/util/timer.h"

namespace {

double CpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

double LoadAverage() {
  double l = 0;
  if (std::FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf", &l) != 1) l = 0;
    std::fclose(f);
  }
  return l;
}

// Peak resident set size of the process, MB (VmHWM).
double PeakRssMb() {
  double kb = 0;
  if (std::FILE* f = std::fopen("/proc/self/status", "r")) {
    char line[256];
    while (std::fgets(line, sizeof(line), f)) {
      if (std::strncmp(line, "VmHWM:", 6) == 0) kb = std::atof(line + 6);
    }
    std::fclose(f);
  }
  return kb / 1024.0;
}

// Resets VmHWM to the current RSS (Linux >= 4.0); false if not possible.
bool ResetPeakRss() {
  std::FILE* f = std::fopen("/proc/self/clear_refs", "w");
  if (!f) return false;
  const bool ok = std::fputs("5", f) >= 0;
  return std::fclose(f) == 0 && ok;
}

// Camera-centre error of `path` against the truth poses, matched by time:
// RMS and max, m, and rotation RMS, deg.
void PrintAte(const char* label, const std::string& path, const orthofuse::ortho::TumTrajectory& truth) {
  const orthofuse::ortho::TumTrajectory est = orthofuse::ortho::ReadTumTrajectory(path);
  std::map<int64_t, const orthofuse::ortho::TumPose*> by_t;
  for (const auto& p : truth.poses) by_t[p.t_ns] = &p;
  double sq = 0, max_m = 0, rot_sq = 0;
  size_t n = 0;
  for (const auto& p : est.poses) {
    auto it = by_t.find(p.t_ns);
    if (it == by_t.end()) continue;
    const double e = (p.world_from_x.translation - it->second->world_from_x.translation).norm();
    const double r = p.world_from_x.rotation.angularDistance(it->second->world_from_x.rotation);
    sq += e * e;
    rot_sq += r * r;
    max_m = std::max(max_m, e);
    ++n;
  }
  std::printf("  %s ATE vs truth: %zu of %zu poses matched, RMS %.4f m, max %.4f m, rotation RMS %.4f deg\n",
              label, n, est.poses.size(), n ? std::sqrt(sq / n) : 0.0, max_m,
              n ? std::sqrt(rot_sq / n) * 180.0 / M_PI : 0.0);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(
        stderr,
        "usage: api_stream_bench FLIGHT OUT [--speed X] [--preview-every N] [--no-batch] [--truth DIR]\n"
        "       [--every K] [--settle W] [--cache | --no-cache] [--tol GSD] [--gain-tol R] [--compare-px N]\n"
        "       [--match-only | --pass-sfm] [--reuse-tol PX] [--decode-ahead N] [--resident-features N]\n"
        "       [--resident-radar N]\n");
    return 2;
  }
  const std::string flight_dir = argv[1], out = argv[2];
  double speed = 4;
  int preview_every = 10;
  bool batch = true;
  std::string truth_dir;
  orthofuse::StreamConfig defaults;
  int every = defaults.provisional_every_frames, settle = defaults.provisional_settle_frames;
  bool cache = defaults.ortho_tile_cache;
  double tol = defaults.tile_tolerance_gsd;
  double gain_tol = defaults.tile_gain_tolerance;
  bool pass_sfm = defaults.provisional_sfm;
  int hold = defaults.hold_fixed_recent_frames;
  int decode_ahead = defaults.decode_ahead_frames;
  double reuse_tol = defaults.match_reuse_tolerance_px;
  int resident_features = defaults.resident_feature_frames;
  int resident_radar = defaults.resident_radar_scans;
  int resident_pairs = defaults.resident_pair_frames;
  double resident_imu = defaults.resident_imu_seconds;
  int compare_px = 4096;
  for (int i = 3; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--speed" && i + 1 < argc) {
      speed = std::atof(argv[++i]);
    } else if (a == "--preview-every" && i + 1 < argc) {
      preview_every = std::atoi(argv[++i]);
    } else if (a == "--no-batch") {
      batch = false;
    } else if (a == "--truth" && i + 1 < argc) {
      truth_dir = argv[++i];
    } else if (a == "--every" && i + 1 < argc) {
      every = std::atoi(argv[++i]);
    } else if (a == "--settle" && i + 1 < argc) {
      settle = std::atoi(argv[++i]);
    } else if (a == "--no-cache") {
      cache = false;
    } else if (a == "--cache") {
      cache = true;
    } else if (a == "--tol" && i + 1 < argc) {
      tol = std::atof(argv[++i]);
    } else if (a == "--gain-tol" && i + 1 < argc) {
      gain_tol = std::atof(argv[++i]);
    } else if (a == "--match-only") {
      pass_sfm = false;
    } else if (a == "--pass-sfm") {
      pass_sfm = true;
    } else if (a == "--hold" && i + 1 < argc) {
      hold = std::atoi(argv[++i]);
    } else if (a == "--decode-ahead" && i + 1 < argc) {
      decode_ahead = std::atoi(argv[++i]);
    } else if (a == "--resident-features" && i + 1 < argc) {
      resident_features = std::atoi(argv[++i]);
    } else if (a == "--resident-radar" && i + 1 < argc) {
      resident_radar = std::atoi(argv[++i]);
    } else if (a == "--resident-imu" && i + 1 < argc) {
      resident_imu = std::atof(argv[++i]);
    } else if (a == "--resident-pairs" && i + 1 < argc) {
      resident_pairs = std::atoi(argv[++i]);
    } else if (a == "--reuse-tol" && i + 1 < argc) {
      reuse_tol = std::atof(argv[++i]);
    } else if (a == "--compare-px" && i + 1 < argc) {
      compare_px = std::atoi(argv[++i]);
    } else {
      std::fprintf(stderr, "api_stream_bench: unknown argument '%s'\n", a.c_str());
      return 2;
    }
  }
  try {
    const orthofuse::Flight flight = orthofuse::ReadFlight(flight_dir);
    orthofuse::Options options;
    orthofuse::Options stream_options = options;
    stream_options.progress = [](const orthofuse::Progress& p) {
      if (p.stage == "preview") {
        std::printf("  preview %d at %.2f s: %d frames pushed, %s\n", p.stage_index, p.elapsed_s,
                    p.frames_received, p.message.c_str());
      }
    };
    orthofuse::Pipeline pipeline(stream_options);
    orthofuse::StreamConfig config = orthofuse::StreamConfigFromFlight(flight_dir);
    config.output_dir = out + "/stream";
    config.preview_every_frames = preview_every;
    config.provisional_every_frames = every;
    config.provisional_settle_frames = settle;
    config.ortho_tile_cache = cache;
    config.provisional_sfm = pass_sfm;
    config.hold_fixed_recent_frames = hold;
    config.decode_ahead_frames = decode_ahead;
    config.match_reuse_tolerance_px = reuse_tol;
    config.resident_feature_frames = resident_features;
    config.resident_radar_scans = resident_radar;
    config.resident_pair_frames = resident_pairs;
    config.resident_imu_seconds = resident_imu;
    config.tile_tolerance_gsd = tol;
    config.tile_gain_tolerance = gain_tol;
    std::printf(
        "api_stream_bench: %s, %zu frames %dx%d, speed %.1fx, preview every %d frames, provisional every %d "
        "(settle %d, %s, tile cache %s, tolerance %.2f GSD), load %.1f\n",
        flight_dir.c_str(), flight.cam.frames.size(), flight.cam.model.width, flight.cam.model.height, speed,
        preview_every, every, settle, pass_sfm ? "SfM passes" : "matching-only passes", cache ? "on" : "off",
        tol, LoadAverage());
    orthofuse::Timer stream_timer;
    const double cpu0 = CpuSeconds();
    pipeline.Start(config);
    orthofuse::api::ReplayOptions replay;
    replay.speed = speed;
    std::thread producer([&] { orthofuse::api::ReplayFlight(flight, pipeline, replay); });
    producer.join();
    const double stream_s = stream_timer.ElapsedSeconds(), cpu_stream = CpuSeconds() - cpu0;
    const orthofuse::StreamStatus st = pipeline.Status();
    const double playback_peak_mb = PeakRssMb();
    orthofuse::Timer finish_timer;
    const double cpu1 = CpuSeconds();
    const orthofuse::Result r = pipeline.Finish();
    const double finish_s = finish_timer.ElapsedSeconds(), cpu_finish = CpuSeconds() - cpu1;
    const double stream_peak_mb = PeakRssMb();
    std::printf("stream: %.2f s wall / %.2f s CPU for the playback (incl. %d previews, last error '%s')\n",
                stream_s, cpu_stream, st.previews, st.last_preview_error.c_str());
    std::printf("  background extraction: %d of %d frames before the last push (%.2f s CPU on its thread)\n",
                st.frames_extracted, st.frames, st.extract_cpu_s);
    std::printf("  peak RSS during the playback (before Finish): %.0f MB\n", playback_peak_mb);
    std::printf("last frame -> Finish() returned: %.2f s wall, %.2f s CPU (load %.1f); %zu/%zu registered\n",
                finish_s, cpu_finish, LoadAverage(), r.num_registered, r.num_frames);
    std::printf("  %d frames extracted live, %d in Finish(); peak RSS (stream + Finish) %.0f MB\n",
                r.frames_extracted_live, static_cast<int>(r.num_frames) - r.frames_extracted_live,
                stream_peak_mb);
    std::printf(
        "  features: resident peak %.2f MB (window %d frames%s), a pass loaded at most %.2f MB; %d frames "
        "spilled, read back by Finish() in %.4f s\n",
        r.stream_feature_bytes_resident_max / 1048576.0, resident_features,
        resident_features == 0 ? ": all in memory" : "", r.stream_feature_bytes_pass_max / 1048576.0,
        r.stream_feature_frames_spilled, r.stream_feature_spill_read_s);
    // What stays O(flight) in the stream (at the last push): the samples
    // (the final fusion and radar DTM use all) and the pair-match cache's
    // keys, priors and counts (its matches beyond the window spilled).
    const double mb = 1048576.0, nf = std::max(1, st.frames);
    const double imu_mb = r.stream_imu_samples_resident_max * sizeof(orthofuse::ImuSample) / mb;
    const double gnss_mb = st.gnss_samples * sizeof(orthofuse::GnssSample) / mb;
    // The radar returns: a window in memory, the rest spilled; the scan
    // records (time, range: 16 B in the flight, 16 B in the store's table)
    // stay.
    const double radar_records_mb = st.radar_scans * 2 * sizeof(orthofuse::RadarScan) / mb;
    std::printf("  radar: %zu returns (%.2f MB), at most %zu in memory (%.2f MB; window %d scans), %zu scans spilled, "
                "read back by Finish() in %.4f s\n",
                st.radar_points, st.radar_points * sizeof(orthofuse::RadarPoint) / mb,
                r.stream_radar_points_resident_max, r.stream_radar_points_resident_max * sizeof(orthofuse::RadarPoint) / mb,
                resident_radar, r.stream_radar_scans_spilled, r.stream_radar_read_s);
    {
      // The IMU: a window in memory (StreamConfig::resident_imu_seconds), the
      // rest spilled; the passes' fusion (stage "fuse") over a window.
      double fuse_wall = 0, fuse_last = 0;
      for (const orthofuse::Result::ProvisionalPass& pp : r.provisional_passes) {
        for (const orthofuse::StageTiming& s : pp.stages) {
          if (s.name == "fuse") {
            fuse_wall += s.wall_s;
            fuse_last = s.wall_s;
          }
        }
      }
      const size_t last_fused = r.provisional_passes.empty() ? 0 : r.provisional_passes.back().imu_samples_fused;
      std::printf(
          "  IMU: %zu samples (%.2f MB), resident peak %zu (%.2f MB; window %.0f s%s), %zu spilled, read back by "
          "Finish() in %.4f s; passes fused at most %zu samples given, the last pass %zu; passes' fuse stage %.3f s "
          "wall in all (last %.3f s)\n",
          st.imu_samples, st.imu_samples * sizeof(orthofuse::ImuSample) / mb, r.stream_imu_samples_resident_max,
          imu_mb, resident_imu, resident_imu == 0 ? ": all in memory" : "", r.stream_imu_samples_spilled,
          r.stream_imu_read_s, r.stream_imu_samples_pass_max, last_fused, fuse_wall, fuse_last);
      // The priors the passes matched with vs Finish()'s (the full smoother's):
      // frames in a pass's window differ as with a full fusion (data after the
      // checkpoint); before it, the kept record.
      const std::string prior_path = config.output_dir + "/prior_trajectory.txt";
      const orthofuse::ortho::TumTrajectory fin = orthofuse::ortho::ReadTumTrajectory(prior_path);
      double dm = 0, dd = 0, old_m = 0, old_d = 0;
      for (const orthofuse::Result::ProvisionalPass& pp : r.provisional_passes) {
        for (size_t i = 0; i < pp.prior_world_from_cam.size() && i < fin.poses.size(); ++i) {
          const orthofuse::Rigid3d a = orthofuse::api::RigidFromTransform(pp.prior_world_from_cam[i], "pass prior");
          const orthofuse::Rigid3d& b = fin.poses[i].world_from_x;
          const double m = (a.translation - b.translation).norm(), d = a.rotation.angularDistance(b.rotation) * 180 / M_PI;
          dm = std::max(dm, m);
          dd = std::max(dd, d);
          // Frames more than 90 s before the pass's last frame (before its window at the default 120 s).
          if (flight.cam.frames[pp.frames - 1].t_ns - flight.cam.frames[i].t_ns > 90'000'000'000LL) {
            old_m = std::max(old_m, m);
            old_d = std::max(old_d, d);
          }
        }
      }
      std::printf("  passes' priors vs Finish()'s: at most %.2f mm, %.4f deg; frames > 90 s before the pass: %.2f mm, "
                  "%.4f deg\n",
                  1e3 * dm, dd, 1e3 * old_m, old_d);
    }
    std::printf(
        "  O(flight) in memory: radar scan records %.2f MB (%.2f kB/frame), IMU resident %.2f MB (%.1f kB/frame), GNSS "
        "%.2f MB (%.1f kB/frame), pair-match cache resident peak %.2f MB (%.1f kB/frame; all in memory "
        "%.2f MB, %.1f kB/frame)\n",
        radar_records_mb, 1024 * radar_records_mb / nf, imu_mb, 1024 * imu_mb / nf, gnss_mb,
        1024 * gnss_mb / nf, r.stream_match_cache_bytes_resident_max / mb,
        r.stream_match_cache_bytes_resident_max / 1024.0 / nf, r.stream_match_cache_bytes / mb,
        r.stream_match_cache_bytes / 1024.0 / nf);
    std::printf(
        "  pairs: window %d frames%s; %zu pairs spilled (file %.2f MB), read back in %.4f s (SfM passes + "
        "Finish())\n",
        resident_pairs, resident_pairs == 0 ? ": all in memory" : "", r.stream_match_pairs_spilled,
        r.stream_match_spill_file_bytes / mb, r.stream_match_spill_read_s);
    double stages_cpu = 0;
    for (const orthofuse::StageTiming& s : r.stages) {
      std::printf("  %-8s %6.2f s wall %6.2f s CPU\n", s.name.c_str(), s.wall_s, s.cpu_s);
      stages_cpu += s.cpu_s;
    }
    std::printf("  (stages sum %.2f s CPU; the rest of Finish() %.2f s CPU)\n", stages_cpu,
                cpu_finish - stages_cpu);
    std::printf(
        "  Finish(): waited %.2f s for the provisional worker; SfM warm-started %d frames (%d held fixed); ortho "
        "tiles reused %zu, rendered %zu (%.1f %% reused)\n",
        r.finish_wait_s, r.frames_warm_started, r.frames_held_fixed, r.tiles_reused, r.tiles_rendered,
        r.tiles_reused + r.tiles_rendered ? 100.0 * r.tiles_reused / double(r.tiles_reused + r.tiles_rendered)
                                          : 0.0);
    std::printf("provisional passes used: %zu (%d completed, last error '%s')\n", r.provisional_passes.size(),
                st.provisional_passes, st.last_provisional_error.c_str());
    double pass_wall = 0, pass_cpu = 0;
    for (const orthofuse::Result::ProvisionalPass& pp : r.provisional_passes) {
      std::printf(
          "  pass %3d frames: %5.2f s wall %5.2f s CPU, %d registered (%d warm), pairs %zu new %zu reused, "
          "%d settled, tiles %zu rendered %zu reused %zu skipped, features of %d frames loaded (%.2f MB), "
          "radar scans gridded %zu of %zu (%zu again);",
          pp.frames, pp.wall_s, pp.cpu_s, pp.registered, pp.warm_started, pp.pairs_matched, pp.pairs_reused,
          pp.settled_frames, pp.tiles_rendered, pp.tiles_reused, pp.tiles_skipped, pp.frames_loaded,
          pp.feature_bytes_loaded / 1048576.0, pp.radar_scans_gridded, pp.radar_scans, pp.radar_scans_regridded);
      for (const orthofuse::StageTiming& s : pp.stages) std::printf(" %s %.2f", s.name.c_str(), s.wall_s);
      std::printf("\n");
      pass_wall += pp.wall_s;
      pass_cpu += pp.cpu_s;
    }
    std::printf("  passes total %.2f s wall, %.2f s CPU\n", pass_wall, pass_cpu);
    if (!r.provisional_passes.empty() && !r.trajectory_path.empty()) {
      // Settling: frame i of a pass at N frames was followed by N - 1 - i
      // frames in it; its pose vs the final one, as a ground shift in output
      // pixels (position change / GSD + rotation change x focal length).
      const orthofuse::ortho::TumTrajectory fin = orthofuse::ortho::ReadTumTrajectory(r.trajectory_path);
      const double gsd = r.ortho_gsd_m, f = flight.cam.model.fx;
      const int max_age = 24;
      std::vector<double> dp(max_age + 1, 0), dr(max_age + 1, 0), gs(max_age + 1, 0);
      for (const orthofuse::Result::ProvisionalPass& pp : r.provisional_passes) {
        if (pp.world_from_cam.size() < static_cast<size_t>(pp.frames))
          continue;  // matching-only pass: no poses
        for (int i = 0; i < pp.frames && i < static_cast<int>(fin.poses.size()); ++i) {
          const int age = std::min(max_age, pp.frames - 1 - i);
          const orthofuse::Rigid3d a = orthofuse::api::RigidFromTransform(pp.world_from_cam[i], "pass pose");
          const orthofuse::Rigid3d& b = fin.poses[i].world_from_x;
          const double p = (a.translation - b.translation).norm(), q = a.rotation.angularDistance(b.rotation);
          dp[age] = std::max(dp[age], p);
          dr[age] = std::max(dr[age], q * 180 / M_PI);
          gs[age] = std::max(gs[age], p / gsd + q * f);
        }
      }
      if (!truth_dir.empty()) {
        const orthofuse::ortho::TumTrajectory tr =
            orthofuse::ortho::ReadTumTrajectory(truth_dir + "/camera_poses.txt");
        for (const orthofuse::Result::ProvisionalPass& pp : r.provisional_passes) {
          if (pp.world_from_cam.size() < static_cast<size_t>(pp.frames))
            continue;  // matching-only pass: no poses
          double sq = 0, rq = 0;
          int n = 0;
          for (int i = 0; i < pp.frames && i < static_cast<int>(tr.poses.size()); ++i) {
            const orthofuse::Rigid3d a =
                orthofuse::api::RigidFromTransform(pp.world_from_cam[i], "pass pose");
            sq += (a.translation - tr.poses[i].world_from_x.translation).squaredNorm();
            const double q = a.rotation.angularDistance(tr.poses[i].world_from_x.rotation) * 180 / M_PI;
            rq += q * q;
            ++n;
          }
          std::printf("  pass %d vs truth: RMS %.4f m, rotation RMS %.4f deg\n", pp.frames, std::sqrt(sq / n),
                      std::sqrt(rq / n));
        }
      }
      // Per pass: its settled frames (older than --settle) vs their final poses.
      for (const orthofuse::Result::ProvisionalPass& pp : r.provisional_passes) {
        if (pp.world_from_cam.size() < static_cast<size_t>(pp.frames))
          continue;  // matching-only pass: no poses
        std::vector<double> shift;
        for (int i = 0; i + settle < pp.frames && i < static_cast<int>(fin.poses.size()); ++i) {
          const orthofuse::Rigid3d a = orthofuse::api::RigidFromTransform(pp.world_from_cam[i], "pass pose");
          const orthofuse::Rigid3d& b = fin.poses[i].world_from_x;
          shift.push_back((a.translation - b.translation).norm() / gsd +
                          a.rotation.angularDistance(b.rotation) * f);
        }
        if (shift.empty()) continue;
        std::sort(shift.begin(), shift.end());
        std::printf(
            "  pass %d: its %zu settled frames vs final: ground shift median %.3f px, 90 %% %.3f px, max "
            "%.3f px\n",
            pp.frames, shift.size(), shift[shift.size() / 2], shift[shift.size() * 9 / 10], shift.back());
      }
      std::printf(
          "  pose in a pass vs final, max over passes, by frames after it in the pass "
          "(ground shift in output px, GSD %.4f m, f %.0f px):\n",
          gsd, f);
      for (int a = 0; a <= max_age; ++a) {
        std::printf("    %2d%s: %.4f m %.4f deg %.3f px\n", a, a == max_age ? "+" : " ", dp[a], dr[a], gs[a]);
      }
    }
    orthofuse::ortho::TumTrajectory truth;
    if (!truth_dir.empty()) {
      truth = orthofuse::ortho::ReadTumTrajectory(truth_dir + "/camera_poses.txt");
      PrintAte("stream", r.trajectory_path, truth);
    }
    if (batch) {
      const bool reset = ResetPeakRss();
      orthofuse::Pipeline b(options);
      orthofuse::Timer t;
      const double c0 = CpuSeconds();
      const orthofuse::Result rb = b.Run(flight_dir, out + "/batch");
      std::printf("batch Run(): %.2f s wall, %.2f s CPU; %zu/%zu registered; peak RSS %.0f MB%s\n",
                  t.ElapsedSeconds(), CpuSeconds() - c0, rb.num_registered, rb.num_frames, PeakRssMb(),
                  reset ? "" : " (VmHWM not reset: max of stream and batch)");
      for (const orthofuse::StageTiming& s : rb.stages) {
        std::printf("  %-8s %6.2f s wall %6.2f s CPU\n", s.name.c_str(), s.wall_s, s.cpu_s);
      }
      if (!truth_dir.empty()) PrintAte("batch", rb.trajectory_path, truth);
      std::printf("stream vs batch: registered %zu vs %zu, points %zu vs %zu, reprojection %.4f vs %.4f px\n",
                  r.num_registered, rb.num_registered, r.num_points3D, rb.num_points3D,
                  r.reprojection_rmse_px, rb.reprojection_rmse_px);
      const orthofuse::ortho::TumTrajectory ts = orthofuse::ortho::ReadTumTrajectory(r.trajectory_path);
      const orthofuse::ortho::TumTrajectory tb = orthofuse::ortho::ReadTumTrajectory(rb.trajectory_path);
      double max_dp = 0;
      size_t n = 0;
      for (size_t i = 0; i < ts.poses.size() && i < tb.poses.size(); ++i) {
        if (ts.poses[i].t_ns != tb.poses[i].t_ns) continue;
        max_dp = std::max(
            max_dp, (ts.poses[i].world_from_x.translation - tb.poses[i].world_from_x.translation).norm());
        ++n;
      }
      std::printf("  trajectories: %zu common poses, max camera-centre difference %.6f m\n", n, max_dp);
      if (!r.ortho_path.empty() && !rb.ortho_path.empty()) {
        const orthofuse::io::GeoTiffRaster os = orthofuse::io::ReadGeoTiff(r.ortho_path, compare_px);
        const orthofuse::io::GeoTiffRaster ob = orthofuse::io::ReadGeoTiff(rb.ortho_path, compare_px);
        std::printf(
            "  ortho: stream %dx%d EPSG:%d x_min %.3f y_max %.3f px %.4f m; batch %dx%d EPSG:%d x_min %.3f "
            "y_max %.3f px %.4f m\n",
            os.full_width, os.full_height, os.geo.epsg, os.geo.x_min_m, os.geo.y_max_m, os.full_pixel_size_m,
            ob.full_width, ob.full_height, ob.geo.epsg, ob.geo.x_min_m, ob.geo.y_max_m, ob.full_pixel_size_m);
        if (os.width == ob.width && os.height == ob.height && os.bands == ob.bands &&
            !os.uint8_pixels.empty() && os.uint8_pixels.size() == ob.uint8_pixels.size()) {
          double sum = 0;
          size_t cnt = 0, differ = 0, within2 = 0, covered = 0, alpha_differ = 0;
          const int bands = os.bands;
          for (size_t i = 0; i < os.uint8_pixels.size(); ++i) {
            const int d = std::abs(int(os.uint8_pixels[i]) - int(ob.uint8_pixels[i]));
            sum += d;
            differ += d > 0;
            ++cnt;
          }
          // Per covered pixel (alpha 255 in both): the largest colour difference.
          double sum_cov = 0;
          for (size_t px = 0; bands == 4 && px * 4 + 3 < os.uint8_pixels.size(); ++px) {
            const uint8_t as = os.uint8_pixels[px * 4 + 3], ab = ob.uint8_pixels[px * 4 + 3];
            if (as != ab) ++alpha_differ;
            if (as != 255 || ab != 255) continue;
            int m = 0;
            for (int c = 0; c < 3; ++c) {
              const int d = std::abs(int(os.uint8_pixels[px * 4 + c]) - int(ob.uint8_pixels[px * 4 + c]));
              m = std::max(m, d);
              sum_cov += d;
            }
            ++covered;
            within2 += m <= 2;
          }
          std::printf("  ortho overview %dx%d: mean |difference| %.4f DN, %zu of %zu samples differ\n",
                      os.width, os.height, sum / cnt, differ, cnt);
          std::printf(
              "  covered pixels: %zu, %.3f %% within 2 DN in every band, mean |difference| %.4f DN; "
              "alpha differs at %zu pixels\n",
              covered, covered ? 100.0 * within2 / covered : 0.0, covered ? sum_cov / (3.0 * covered) : 0.0,
              alpha_differ);
        }
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "api_stream_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
