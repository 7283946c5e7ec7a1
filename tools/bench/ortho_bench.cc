// Ortho stage speed on the flight size: a simulated RTK road flight
// of 84 frames of 1920x1080, rendered once and cached as JPEGs in a folder
// (reused by later runs), frames streamed from disk as the pipeline does.
// Builds the orthophoto at native GSD with the truth poses over the truth
// terrain (or the radar DTM), best of N runs, and prints the stage breakdown
// (geometry, illumination incl. reduced decodes, tiles incl. full decodes,
// GeoTIFF write). With --evaluate it also reads ortho.tif back and prints
// geolocation RMS and coverage against the truth.
// --warm F (tile cache, tile_cache.h): per run, a cold ortho of all frames,
// then a tile cache filled by UpdateOrthoTileCache from the first F of the
// frames with their poses perturbed by --perturb-mm (the stream's
// provisional poses), then the final ortho of all frames with that cache:
// wall, CPU, tiles reused / rendered, pixel difference to the cold file.
// --flight DIR reads the frames of that (read-only) flight folder instead of
// the bench's own cache (it must be the same simulation: road, --seed,
// --frames, 1920x1080), outputs in a temp folder.
// --frames-in-memory decodes every frame once before the runs and serves
// them from memory: the tiles stage is then the rendering alone (no JPEG
// decodes), the part orthophoto.cc's per-cell code costs.
// --no-interpolation projects every cell exactly (OrthoOptions::interpolate_blocks).
// --compare REF.tif compares the last run's ortho.tif with REF.tif (e.g. the
// same command of another build): covered cells within 1 and 2 DN, max.
// ortho_bench --compare-only A.tif B.tif does only that (no simulation).
//   ortho_bench [--cache DIR] [--flight DIR] [--frames N] [--seed N] [--runs N] [--gsd M]
//               [--dtm truth|radar] [--threads N] [--deflate LEVEL] [--cache-frames N] [--tile-px N]
//               [--no-write] [--sfm-points N] [--no-fast-path] [--no-interpolation] [--evaluate]
//               [--frames-in-memory] [--compare REF.tif] [--out TIF]
//               [--warm F] [--perturb-mm MM] [--tolerance-gsd T]
#include <omp.h>
#include <sys/resource.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/evaluate.h"
#include "orthofuse/ortho/ortho_terrain.h"
#include "orthofuse/ortho/orthophoto.h"
#include "orthofuse/ortho/tile_cache.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/util/timer.h"

using namespace orthofuse;

namespace {

int Usage() {
  std::fprintf(
      stderr,
      "usage: ortho_bench [--cache DIR] [--frames N] [--seed N] [--runs N] [--gsd M] [--dtm truth|radar]\n"
      "                   [--threads N] [--deflate LEVEL] [--cache-frames N] [--tile-px N] [--no-write]\n"
      "                   [--sfm-points N] [--no-fast-path] [--no-interpolation] [--evaluate] [--flight DIR]\n"
      "                   [--frames-in-memory] [--compare REF.tif] [--out TIF]\n"
      "                   [--warm F] [--perturb-mm MM] [--tolerance-gsd T]\n");
  return 2;
}

terrain::Terrain TruthTerrain(const sim::Truth& t) {
  terrain::GridGeometry g;
  g.x0_m = t.grid_x0_m;
  g.y0_m = t.grid_y0_m;
  g.cell_m = t.grid_cell_m;
  g.cols = t.grid_cols;
  g.rows = t.grid_rows;
  return terrain::Terrain(g, t.grid_height_m);
}

std::string Breakdown(const ortho::OrthoReport& r) {
  char b[400];
  std::snprintf(b, sizeof b,
                "wall %.3f s = geometry %.3f + illumination %.3f + tiles %.3f + write %.3f; cpu %.3f s = "
                "%.3f + %.3f + %.3f + %.3f",
                r.total_s, r.geometry_s, r.illumination_s, r.tiles_s, r.write_s, r.total_cpu_s,
                r.geometry_cpu_s, r.illumination_cpu_s, r.tiles_cpu_s, r.write_cpu_s);
  return b;
}

// Prints how the RGBA GeoTIFF `a` differs from `b` over the cells covered in
// both: fractions within 1 and 2 DN (all colour bands), the largest difference.
void PrintComparison(const std::string& a_path, const std::string& b_path) {
  const io::GeoTiffRaster a = io::ReadGeoTiff(a_path), b = io::ReadGeoTiff(b_path);
  const ortho::RgbaDifference d = ortho::CompareRgba(a, b);
  if (!d.comparable) {
    std::printf("compare %s with %s: not comparable (size or bands differ)\n", a_path.c_str(), b_path.c_str());
    return;
  }
  size_t within1 = 0;  // CompareRgba counts within 2
  for (size_t i = 0; i + 3 < a.uint8_pixels.size(); i += 4) {
    if (a.uint8_pixels[i + 3] == 0 || b.uint8_pixels[i + 3] == 0) continue;
    int m = 0;
    for (int ch = 0; ch < 3; ++ch)
      m = std::max(m, std::abs(static_cast<int>(a.uint8_pixels[i + ch]) - b.uint8_pixels[i + ch]));
    within1 += m <= 1;
  }
  std::printf(
      "compare %s with %s: %zu covered cells, %.5f %% within 1 DN, %.5f %% within 2 DN, max %d DN, mean of "
      "the largest band difference %.4f DN; %zu cells covered in one only\n",
      a_path.c_str(), b_path.c_str(), d.covered, d.covered ? 100.0 * within1 / d.covered : 0.0,
      100.0 * d.WithinTwoFraction(), d.max, d.mean_max, d.alpha_mismatch);
}

// --warm: cold ortho vs the final ortho with a cache filled from the first
// `fraction` of the frames at perturbed poses, `runs` times.
int WarmBench(const Flight& flight, const sim::SimulatedFlight& s, const terrain::Terrain& terrain,
              const LocalFrame& frame, const ortho::OrthoOptions& opt, const std::string& dir, int runs,
              double fraction, double perturb_mm, uint64_t seed) {
  const std::vector<Rigid3d>& poses = s.truth.world_from_cam;
  const size_t n = poses.size(), part = static_cast<size_t>(std::lround(fraction * n));
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, 1e-3 * perturb_mm);
  std::vector<Rigid3d> early(poses.begin(), poses.begin() + part);
  for (Rigid3d& p : early) {
    p.translation += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    // The same order of magnitude as an angle: perturb_mm at 50 m.
    const Eigen::Vector3d w(noise(rng) / 50.0, noise(rng) / 50.0, noise(rng) / 50.0);
    p.rotation = (Eigen::Quaterniond(
                      Eigen::AngleAxisd(w.norm(), w.norm() > 0 ? w.normalized() : Eigen::Vector3d::UnitZ())) *
                  p.rotation)
                     .normalized();
  }
  std::printf(
      "warm: cache from the first %zu of %zu frames, poses perturbed by %.1f mm (sigma per axis, "
      "and the angle of %.1f mm at 50 m), tolerance %.2f GSD, gains %.3f\n",
      part, n, perturb_mm, perturb_mm, opt.tile_cache_tolerance_gsd, opt.tile_cache_gain_tolerance);
  const std::string cold_tif = dir + "/ortho_cold.tif", warm_tif = dir + "/ortho_warm.tif";
  std::vector<double> cold_wall, cold_cpu, warm_wall, warm_cpu;
  ortho::OrthoReport last_warm, last_fill;
  for (int r = 0; r < runs; ++r) {
    const ortho::OrthoReport cold = ortho::BuildOrthophoto(
        ortho::FramesFromFlight(flight.cam), flight.cam.model, poses, terrain, frame, opt, cold_tif);
    std::printf("run %d cold:  %s\n", r + 1, Breakdown(cold).c_str());
    ortho::OrthoTileCache cache;
    ortho::FrameSource first = ortho::FramesFromFlight(flight.cam);
    first.num_frames = part;
    const ortho::OrthoReport fill = ortho::UpdateOrthoTileCache(
        first, flight.cam.model, early, terrain, frame, opt, std::vector<bool>(part, true), &cache);
    std::printf("run %d fill:  %s; %zu tiles rendered, %.1f MB cached\n", r + 1, Breakdown(fill).c_str(),
                fill.tiles_rendered, 1e-6 * fill.cache_bytes);
    ortho::OrthoOptions with = opt;
    with.tile_cache = &cache;
    const ortho::OrthoReport w = ortho::BuildOrthophoto(ortho::FramesFromFlight(flight.cam), flight.cam.model,
                                                        poses, terrain, frame, with, warm_tif);
    std::printf("run %d final: %s; tiles %zu reused, %zu rendered of %zu; %zu frame loads; gauge %.5f\n",
                r + 1, Breakdown(w).c_str(), w.tiles_reused, w.tiles_rendered, w.tiles_processed,
                w.frame_loads, w.cache_gain_gauge);
    std::printf(
        "  rendered because: %zu not cached, %zu options, %zu frames, %zu pose, %zu gain, %zu terrain\n",
        w.cache_miss_absent, w.cache_miss_options, w.cache_miss_frames, w.cache_miss_pose, w.cache_miss_gain,
        w.cache_miss_terrain);
    cold_wall.push_back(cold.total_s);
    cold_cpu.push_back(cold.total_cpu_s);
    warm_wall.push_back(w.total_s);
    warm_cpu.push_back(w.total_cpu_s);
    last_warm = w;
    last_fill = fill;
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  const ortho::RgbaDifference d = ortho::CompareRgba(io::ReadGeoTiff(warm_tif), io::ReadGeoTiff(cold_tif));
  std::printf(
      "final vs cold pixels: %.4f %% of %zu covered cells within 2 levels, mean %.3f, max %d; "
      "%zu cells covered in one only\n",
      100.0 * d.WithinTwoFraction(), d.covered, d.mean_max, d.max, d.alpha_mismatch);
  if (!d.comparable) std::printf("  (the two rasters differ in size: not compared)\n");
  std::printf("cold  over %d runs: wall median %.3f s, cpu median %.3f s\n", runs, median(cold_wall),
              median(cold_cpu));
  std::printf("final over %d runs: wall median %.3f s, cpu median %.3f s (tiles %zu reused, %zu rendered)\n",
              runs, median(warm_wall), median(warm_cpu), last_warm.tiles_reused, last_warm.tiles_rendered);
  std::printf("ratio cold / final: wall %.2fx, cpu %.2fx; cache %.1f MB for %zu tiles\n",
              median(cold_wall) / median(warm_wall), median(cold_cpu) / median(warm_cpu),
              1e-6 * last_warm.cache_bytes, last_warm.tiles_processed);
  std::printf("final report:\n%s\n", last_warm.Summary().c_str());
  return 0;
}
}  // namespace

int main(int argc, char** argv) {
  if (argc == 4 && std::string(argv[1]) == "--compare-only") {
    PrintComparison(argv[2], argv[3]);
    return 0;
  }
  std::string cache = (std::filesystem::temp_directory_path() / "orthofuse_ortho_bench").string();
  std::string dtm = "truth";
  int frames = 84, runs = 3, threads = 0, deflate = 0, cache_frames = 0, sfm_points = 0, tile_px = 0;
  uint64_t seed = 1;
  double gsd = 0, warm = 0, perturb_mm = 2.0, tolerance_gsd = -1;
  std::string flight_dir;
  bool evaluate = false, no_write = false, no_fast_path = false, in_memory = false, no_interp = false;
  std::string compare_tif, out_tif;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--evaluate" || a == "--no-write" || a == "--no-fast-path") {
      (a == "--evaluate" ? evaluate : a == "--no-write" ? no_write : no_fast_path) = true;
      continue;
    }
    if (a == "--frames-in-memory" || a == "--no-interpolation") {
      (a == "--frames-in-memory" ? in_memory : no_interp) = true;
      continue;
    }
    if (i + 1 >= argc) return Usage();
    const char* v = argv[++i];
    if (a == "--cache")
      cache = v;
    else if (a == "--frames")
      frames = std::atoi(v);
    else if (a == "--seed")
      seed = std::strtoull(v, nullptr, 10);
    else if (a == "--runs")
      runs = std::max(1, std::atoi(v));
    else if (a == "--gsd")
      gsd = std::atof(v);
    else if (a == "--dtm")
      dtm = v;
    else if (a == "--threads")
      threads = std::atoi(v);
    else if (a == "--deflate")
      deflate = std::atoi(v);
    else if (a == "--cache-frames")
      cache_frames = std::atoi(v);
    else if (a == "--tile-px")
      tile_px = std::atoi(v);
    else if (a == "--sfm-points")
      sfm_points = std::atoi(v);
    else if (a == "--flight")
      flight_dir = v;
    else if (a == "--warm")
      warm = std::atof(v);
    else if (a == "--perturb-mm")
      perturb_mm = std::atof(v);
    else if (a == "--tolerance-gsd")
      tolerance_gsd = std::atof(v);
    else if (a == "--compare")
      compare_tif = v;
    else if (a == "--out")
      out_tif = v;
    else
      return Usage();
  }
  if (dtm != "truth" && dtm != "radar") return Usage();
  if ((evaluate || !compare_tif.empty()) && no_write) return Usage();
  if (warm < 0 || warm >= 1 || (warm > 0 && (no_write || evaluate))) return Usage();

  sim::SimOptions o;
  o.scene = sim::SceneKind::kRoad;
  o.seed = seed;
  o.num_frames = frames;
  Timer timer;
  const sim::SimulatedFlight s = sim::Simulate(o);
  std::printf("simulate: %d frames %dx%d road seed %llu in %.2f s\n", frames, o.width, o.height,
              static_cast<unsigned long long>(seed), timer.ElapsedSeconds());
  if (!flight_dir.empty())
    cache = (std::filesystem::temp_directory_path() / "orthofuse_ortho_bench_out").string();
  const std::string stamp_path = cache + "/bench.stamp";
  const std::string stamp = "road " + std::to_string(seed) + " " + std::to_string(frames) + " 1920x1080\n";
  std::string old;
  if (std::ifstream in(stamp_path); in) std::getline(in, old);
  if (!flight_dir.empty()) {
    std::filesystem::create_directories(cache);
    std::printf("frames of %s\n", flight_dir.c_str());
  } else if (old + "\n" != stamp) {
    timer.Restart();
    std::filesystem::remove_all(cache);
    sim::WriteSimulation(s, cache);
    std::ofstream(stamp_path) << stamp;
    std::printf("rendered and cached the frames in %s in %.2f s\n", cache.c_str(), timer.ElapsedSeconds());
  } else {
    std::printf("frames cached in %s\n", cache.c_str());
  }
  FlightReadOptions ro;
  ro.check_frames = false;
  const Flight flight = ReadFlight(flight_dir.empty() ? cache + "/flight" : flight_dir, ro);
  if (flight.cam.model.width != o.width || flight.cam.model.height != o.height ||
      flight.cam.frames.size() != s.truth.world_from_cam.size()) {
    std::fprintf(stderr, "%s: not the simulated flight (%zu frames of %dx%d)\n", flight_dir.c_str(),
                 flight.cam.frames.size(), flight.cam.model.width, flight.cam.model.height);
    return 1;
  }
  const LocalFrame frame(o.origin);

  terrain::Terrain terrain;
  timer.Restart();
  if (dtm == "truth") {
    terrain = TruthTerrain(s.truth);
  } else {
    terrain = terrain::BuildRadarTerrain(*s.flight.radar,
                                         [&](int64_t t) { return s.truth.WorldFromBodyAt(t); }, {});
  }
  std::printf("terrain (%s): %d x %d cells of %.2f m in %.2f s\n", dtm.c_str(), terrain.geometry().cols,
              terrain.geometry().rows, terrain.geometry().cell_m, timer.ElapsedSeconds());
  // Terrain error under the flight (within 30 m of a camera), what the ortho
  // geolocation multiplies by tan(view angle).
  auto terrain_error = [&](const terrain::Terrain& t) {
    double e2 = 0;
    size_t n = 0;
    for (double x = -300; x <= 300; x += 1.0) {
      for (double y = -300; y <= 300; y += 1.0) {
        bool near = false;
        for (const Rigid3d& p : s.truth.world_from_cam) {
          near = near || (p.translation.head<2>() - Eigen::Vector2d(x, y)).norm() < 30;
        }
        const double h = t.Height(x, y);
        if (!near || !std::isfinite(h)) continue;
        const double e = h - s.scene->GroundHeight(x, y);
        e2 += e * e;
        ++n;
      }
    }
    return std::sqrt(e2 / std::max<size_t>(n, 1));
  };
  if (evaluate) std::printf("terrain rms error under the flight: %.3f m\n", terrain_error(terrain));
  if (sfm_points > 0) {
    // Stand-ins for RTK SfM points: ground points under the frames (where
    // features are triangulated), 2 cm noise, 5 % on tree crowns (+6 m).
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> noise(0.0, 0.02);
    std::uniform_real_distribution<double> u(-1, 1), unit(0, 1);
    std::vector<Eigen::Vector3d> pts;
    for (int k = 0; k < sfm_points; ++k) {
      const Rigid3d& p = s.truth.world_from_cam[k % s.truth.world_from_cam.size()];
      const double x = p.translation.x() + 30 * u(rng), y = p.translation.y() + 30 * u(rng);
      pts.emplace_back(x, y, s.scene->GroundHeight(x, y) + noise(rng) + (unit(rng) < 0.05 ? 6.0 : 0.0));
    }
    timer.Restart();
    ortho::TerrainFusionReport fr;
    terrain = ortho::FuseTerrainWithPoints(terrain, pts, {}, &fr);
    std::printf(
        "fused with %d SfM-like points in %.2f s: offset %.3f m, %zu kept, residual rms %.3f -> %.3f m\n",
        sfm_points, timer.ElapsedSeconds(), fr.global_offset_m, fr.points_kept, fr.rms_residual_before_m,
        fr.rms_residual_after_m);
    if (evaluate) std::printf("fused terrain rms error under the flight: %.3f m\n", terrain_error(terrain));
  }

  ortho::OrthoOptions opt;
  opt.gsd_m = gsd;
  opt.threads = threads;
  if (deflate > 0) opt.tiff.deflate_level = deflate;
  if (cache_frames > 0) opt.max_cached_frames = cache_frames;
  if (tile_px > 0) opt.tile_px = tile_px;
  opt.block_fast_path = !no_fast_path;
  opt.interpolate_blocks = !no_interp;
  const std::string out = out_tif.empty() ? cache + "/ortho.tif" : out_tif;
  // The frames: decoded per use from the files (as the pipeline), or once
  // before the runs (--frames-in-memory).
  ortho::FrameSource source = ortho::FramesFromFlight(flight.cam);
  std::vector<ortho::FrameImage> decoded;
  if (in_memory) {
    timer.Restart();
    decoded.resize(source.num_frames);
    for (size_t i = 0; i < decoded.size(); ++i) decoded[i] = source.load(i);
    source.load = [&decoded](size_t i) { return decoded.at(i); };
    std::printf("frames in memory: %zu decoded in %.2f s\n", decoded.size(), timer.ElapsedSeconds());
  }
  std::printf("threads: %d\n", threads > 0 ? threads : omp_get_max_threads());
  double best = 1e30;
  ortho::OrthoReport best_report;
  auto peak_rss_mb = [] {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return u.ru_maxrss / 1024.0;
  };
  const double rss_before = peak_rss_mb();
  std::vector<double> walls, cpus;
  auto minor_faults = [] {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return static_cast<long>(u.ru_minflt);
  };
  if (tolerance_gsd >= 0) opt.tile_cache_tolerance_gsd = tolerance_gsd;
  if (warm > 0) return WarmBench(flight, s, terrain, frame, opt, cache, runs, warm, perturb_mm, seed);
  for (int r = 0; r < runs; ++r) {
    ortho::OrthoReport rep;
    const long faults0 = minor_faults();
    if (no_write) {
      ortho::ComputeOrthophoto(source, flight.cam.model, s.truth.world_from_cam, terrain, frame, opt, &rep);
    } else {
      rep = ortho::BuildOrthophoto(source, flight.cam.model, s.truth.world_from_cam, terrain, frame, opt, out);
    }
    std::printf(
        "run %d: wall %.3f s = geometry %.3f + illumination %.3f + tiles %.3f + write %.3f; cpu %.3f s = "
        "%.3f + %.3f + %.3f + %.3f\n",
        r + 1, rep.total_s, rep.geometry_s, rep.illumination_s, rep.tiles_s, rep.write_s, rep.total_cpu_s,
        rep.geometry_cpu_s, rep.illumination_cpu_s, rep.tiles_cpu_s, rep.write_cpu_s);
    std::printf("  page faults: %ld minor\n", minor_faults() - faults0);
    walls.push_back(rep.total_s);
    cpus.push_back(rep.total_cpu_s);
    if (rep.total_s < best) {
      best = rep.total_s;
      best_report = rep;
    }
  }
  std::sort(walls.begin(), walls.end());
  std::sort(cpus.begin(), cpus.end());
  std::printf("ortho stage over %d runs: wall min %.3f median %.3f s; cpu min %.3f median %.3f s\n", runs,
              walls.front(), walls[walls.size() / 2], cpus.front(), cpus[cpus.size() / 2]);
  std::printf("peak RSS %.0f MB (%.0f MB before the ortho runs: simulation, terrain)\n", peak_rss_mb(),
              rss_before);
  std::printf("best of %d:\n%s\n", runs, best_report.Summary().c_str());
  std::printf("cells: %.1f M (%.1f M covered)", 1e-6 * best_report.width * best_report.height,
              1e-6 * best_report.cells_covered);
  if (!no_write) std::printf("; file %.1f MB", 1e-6 * std::filesystem::file_size(out));
  std::printf("\n");

  if (!compare_tif.empty()) PrintComparison(out, compare_tif);

  if (evaluate) {
    timer.Restart();
    const ortho::OrthoImage img = ortho::OrthoFromGeoTiff(io::ReadGeoTiff(out), out);
    const ortho::MapProjection proj(frame, img.geo.epsg);
    const ortho::GeolocationResult g = ortho::EvaluateGeolocation(img, proj, *s.scene, {});
    const ortho::CoverageResult c =
        ortho::EvaluateCoverage(img, proj, *s.scene, s.flight.cam.model, s.truth.world_from_cam, 8);
    std::printf(
        "evaluate (%.1f s): geolocation rms %.3f GSD (%.4f m), p95 %.3f GSD over %zu of %zu patches; "
        "coverage %.2f %% of the flown footprint (%.0f m^2)\n",
        timer.ElapsedSeconds(), g.rms_px, g.rms_m, g.p95_px, g.patches_used, g.patches_tried,
        100.0 * c.fraction, c.footprint_area_m2);
  }
  return 0;
}
