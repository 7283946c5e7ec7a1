#include "orthofuse/ortho/orthophoto.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>

#include "io/gdal_cli.h"
#include "ortho/ortho_fixture.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/evaluate.h"
#include "orthofuse/ortho/map_projection.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/error.h"
#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using testing::GetSmallFlight;
using ::testing::HasSubstr;
using testing::SmallFlight;

ortho::OrthoImage Build(const SmallFlight& f, const ortho::OrthoOptions& opt,
                        ortho::OrthoReport* report = nullptr, const std::vector<Rigid3d>* poses = nullptr) {
  return ortho::ComputeOrthophoto(f.Source(), f.sim.flight.cam.model,
                                  poses ? *poses : f.sim.truth.world_from_cam, f.truth_terrain, f.frame, opt,
                                  report);
}

// The done-when targets on the small flight with truth poses and terrain:
// geolocation (patch NCC against the truth texture), coverage of the flown
// footprint, and no brightness step across the seams.
TEST(Orthophoto, GeolocationCoverageAndSeamsOnASimulatedFlight) {
  const SmallFlight& f = GetSmallFlight();
  ortho::OrthoOptions opt;
  opt.keep_source_map = true;
  ortho::OrthoReport report;
  const ortho::OrthoImage img = Build(f, opt, &report);
  // Native GSD: the median pixel footprint, ~50 m AGL / fx (357.5 px) off nadir a bit larger.
  EXPECT_GT(report.gsd_m, 0.135);
  EXPECT_LT(report.gsd_m, 0.150);
  EXPECT_EQ(report.geo.epsg, 32632);
  EXPECT_EQ(report.frames_used, f.num_frames());
  EXPECT_EQ(report.frames_skipped, 0u);

  const ortho::MapProjection proj(f.frame, 0);
  const ortho::GeolocationResult g = ortho::EvaluateGeolocation(img, proj, *f.sim.scene, {});
  EXPECT_GE(g.patches_used, 40u);
  // Exact poses and terrain: only resampling is left, far below the 1.5 GSD target.
  EXPECT_LT(g.rms_px, 0.15);
  EXPECT_LT(g.p95_px, 0.3);
  EXPECT_LT(std::abs(g.mean_east_m), 0.05 * report.gsd_m);
  EXPECT_LT(std::abs(g.mean_north_m), 0.05 * report.gsd_m);

  const ortho::CoverageResult c =
      ortho::EvaluateCoverage(img, proj, *f.sim.scene, f.sim.flight.cam.model, f.sim.truth.world_from_cam, 2);
  EXPECT_GT(c.footprint_samples, 10000u);
  EXPECT_GE(c.fraction, 0.99);

  // Seams: the simulator's exposure changes by ~8 % between frames; right at
  // the seams and just outside the feather band the step must be < 1 %.
  const std::vector<float> truth =
      ortho::RenderTruthGrey(img, proj, *f.sim.scene, 0, 0, img.width, img.height);
  for (int gap : {0, 9}) {
    ortho::SeamOptions so;
    so.gap_px = gap;
    const ortho::SeamResult s = ortho::EvaluateSeams(img, truth, so);
    EXPECT_GE(s.seams.size(), 15u) << "gap " << gap;
    EXPECT_LT(s.rms_step, 0.01) << "gap " << gap;
    EXPECT_LT(s.max_abs_step, 0.03) << "gap " << gap;
  }
}

// The seam measure sees the exposure patchwork when normalisation and
// blending are off, and feathering alone already softens the step at the
// seam (the test above could not pass by blindness of the measure).
TEST(Orthophoto, SeamStepsShowWithoutNormalisationAndShrinkWithFeathering) {
  const SmallFlight& f = GetSmallFlight();
  const ortho::MapProjection proj(f.frame, 0);
  ortho::OrthoOptions opt;
  opt.keep_source_map = true;
  opt.illumination.enabled = false;
  opt.feather_px = 0;
  const ortho::OrthoImage hard = Build(f, opt);
  opt.feather_px = 16;
  const ortho::OrthoImage soft = Build(f, opt);
  const std::vector<float> truth =
      ortho::RenderTruthGrey(hard, proj, *f.sim.scene, 0, 0, hard.width, hard.height);
  const ortho::SeamResult s_hard = ortho::EvaluateSeams(hard, truth, {});
  const ortho::SeamResult s_soft = ortho::EvaluateSeams(soft, truth, {});
  EXPECT_GT(s_hard.rms_step, 0.03);
  EXPECT_LT(s_soft.rms_step, 0.6 * s_hard.rms_step);
}

TEST(Orthophoto, GeoTiffReadsBackWithGdal) {
  if (!testing::HaveGdalTools()) GTEST_SKIP() << "gdalinfo / gdallocationinfo not on PATH";
  const SmallFlight& f = GetSmallFlight();
  const std::string path = testing::MakeTempDir("ortho") + "/ortho.tif";
  const ortho::OrthoReport report = ortho::BuildOrthophoto(
      f.Source(), f.sim.flight.cam.model, f.sim.truth.world_from_cam, f.truth_terrain, f.frame, {}, path);
  const std::string info = testing::GdalInfo(path);
  EXPECT_THAT(info, HasSubstr("ID[\"EPSG\",32632]"));
  EXPECT_THAT(info,
              HasSubstr("Size is " + std::to_string(report.width) + ", " + std::to_string(report.height)));
  double ox, oy, px, py;
  ASSERT_TRUE(testing::ParseGdalPair(info, "Origin", &ox, &oy)) << info;
  ASSERT_TRUE(testing::ParseGdalPair(info, "Pixel Size", &px, &py)) << info;
  EXPECT_NEAR(ox, report.geo.x_min_m, 1e-6);
  EXPECT_NEAR(oy, report.geo.y_max_m, 1e-6);
  EXPECT_NEAR(px, report.gsd_m, 1e-9);
  EXPECT_NEAR(py, -report.gsd_m, 1e-9);
  EXPECT_THAT(info, HasSubstr("ColorInterp=Alpha"));
  EXPECT_THAT(info, HasSubstr("Overviews:"));

  // A known ground point: the nadir of frame 3, to UTM through GeographicLib
  // directly (not our map projection); GDAL must find the same pixel, with
  // data and the value our raster has there.
  const io::GeoTiffRaster r = io::ReadGeoTiff(path);
  const Eigen::Vector3d c = f.sim.truth.world_from_cam[3].translation;
  const Eigen::Vector3d nadir(c.x(), c.y(), f.truth_terrain.Height(c.x(), c.y()));
  const Eigen::Vector3d utm = f.frame.EnuToUtm(nadir);
  int status = 0;
  char cmd[1024];
  std::snprintf(cmd, sizeof(cmd), "gdallocationinfo -geoloc '%s' %.4f %.4f", path.c_str(), utm.x(), utm.y());
  const std::string out = testing::RunCommand(cmd, &status);
  ASSERT_EQ(status, 0) << out;
  int col = -1, row = -1;
  const size_t at = out.find("Location: (");
  ASSERT_NE(at, std::string::npos) << out;
  ASSERT_EQ(std::sscanf(out.c_str() + at, "Location: (%dP,%dL)", &col, &row), 2) << out;
  EXPECT_EQ(col, static_cast<int>(std::floor((utm.x() - report.geo.x_min_m) / report.gsd_m)));
  EXPECT_EQ(row, static_cast<int>(std::floor((report.geo.y_max_m - utm.y()) / report.gsd_m)));
  ASSERT_GE(col, 0);
  ASSERT_GE(row, 0);
  const uint8_t* px_ours = r.uint8_pixels.data() + (static_cast<size_t>(row) * r.width + col) * 4;
  EXPECT_EQ(px_ours[3], 255);
  for (int band = 1; band <= 4; ++band) {
    std::snprintf(cmd, sizeof(cmd), "gdallocationinfo -valonly -b %d -geoloc '%s' %.4f %.4f", band,
                  path.c_str(), utm.x(), utm.y());
    const std::string v = testing::RunCommand(cmd, &status);
    ASSERT_EQ(status, 0) << v;
    EXPECT_EQ(std::atoi(v.c_str()), px_ours[band - 1]) << "band " << band;
  }
}

// Same input, same output, whatever the thread count and the frame cache
// size (a cache of 2 frames re-decodes frames but must not change a pixel).
TEST(Orthophoto, DeterministicAcrossThreadsAndCacheSizes) {
  const SmallFlight& f = GetSmallFlight();
  ortho::OrthoOptions opt;
  opt.threads = 2;
  opt.tile_px = 128;
  ortho::OrthoReport r2;
  const ortho::OrthoImage a = Build(f, opt, &r2);
  opt.threads = 1;
  opt.max_cached_frames = 2;
  ortho::OrthoReport r1;
  const ortho::OrthoImage b = Build(f, opt, &r1);
  ASSERT_EQ(a.width, b.width);
  ASSERT_EQ(a.height, b.height);
  EXPECT_TRUE(a.rgba == b.rgba);
  EXPECT_EQ(r2.frame_loads, f.num_frames());  // the default cache holds the window
  EXPECT_GT(r1.frame_loads, f.num_frames());  // 2 frames do not
  EXPECT_EQ(r1.cells_covered, r2.cells_covered);
  // The tile size only moves the exact/interpolated map corners (< 1e-6 m):
  // at most a rounding step of one level in a few cells. The grid's corners
  // are on the lattice of tiles, so the 512 px grid holds the 128 px one
  // (same GSD, origin on the 128 px lattice) with empty cells around it.
  opt.tile_px = 512;
  const ortho::OrthoImage c = Build(f, opt);
  ASSERT_EQ(c.geo.pixel_size_m, a.geo.pixel_size_m);
  const double gsd = a.geo.pixel_size_m;
  const int dx = static_cast<int>(std::lround((a.geo.x_min_m - c.geo.x_min_m) / gsd));
  const int dy = static_cast<int>(std::lround((c.geo.y_max_m - a.geo.y_max_m) / gsd));
  ASSERT_TRUE(dx >= 0 && dy >= 0 && dx + a.width <= c.width && dy + a.height <= c.height);
  EXPECT_EQ(dx % 128, 0);
  EXPECT_EQ(dy % 128, 0);
  size_t differ = 0, outside = 0;
  int worst = 0;
  for (int row = 0; row < c.height; ++row) {
    for (int col = 0; col < c.width; ++col) {
      const uint8_t* pc = &c.rgba[(static_cast<size_t>(row) * c.width + col) * 4];
      const int ra = row - dy, ca = col - dx;
      if (ra < 0 || ca < 0 || ra >= a.height || ca >= a.width) {
        outside += pc[3] != 0;
        continue;
      }
      const uint8_t* pa = &a.rgba[(static_cast<size_t>(ra) * a.width + ca) * 4];
      for (int ch = 0; ch < 4; ++ch) {
        const int d = std::abs(static_cast<int>(pa[ch]) - static_cast<int>(pc[ch]));
        differ += d != 0;
        worst = std::max(worst, d);
      }
    }
  }
  EXPECT_EQ(outside, 0u);
  EXPECT_LE(worst, 1);
  EXPECT_LT(differ, a.rgba.size() / 1000);
}

// Cells whose source frame (largest blend weight) differs between two orthos
// of the same grid: with interpolated seam distances only cells on a seam
// (both weights ~1/2) may flip.
size_t SourceMismatches(const ortho::OrthoImage& a, const ortho::OrthoImage& b) {
  size_t n = 0;
  for (size_t i = 0; i < a.source_frame.size() && i < b.source_frame.size(); ++i)
    n += a.source_frame[i] != b.source_frame[i];
  return n + (a.source_frame.size() != b.source_frame.size() ? 1000000000 : 0);
}

// The block paths (single-frame blocks, two-frame seam blocks) are an
// optimisation only: with exact per-cell projections, bit-identical output
// with and without them, with and without feathering.
TEST(Orthophoto, BlockFastPathChangesNothing) {
  const SmallFlight& f = GetSmallFlight();
  for (double feather : {16.0, 0.0}) {
    ortho::OrthoOptions opt;
    opt.feather_px = feather;
    opt.keep_source_map = true;
    opt.interpolate_blocks = false;
    ortho::OrthoReport report;
    const ortho::OrthoImage fast = Build(f, opt, &report);
    // Both block paths are exercised: single-frame blocks, and (with
    // feathering) the two-frame blocks along the seams.
    EXPECT_GT(report.cells_fast_path, report.cells_covered / 5) << "feather " << feather;
    if (feather > 0) {
      EXPECT_GT(report.cells_pair_path, report.cells_covered / 20);
    }
    EXPECT_EQ(report.cells_interpolated, 0u);
    opt.block_fast_path = false;
    ortho::OrthoReport slow_report;
    const ortho::OrthoImage slow = Build(f, opt, &slow_report);
    EXPECT_EQ(slow_report.cells_fast_path + slow_report.cells_pair_path, 0u);
    EXPECT_TRUE(fast.rgba == slow.rgba) << "feather " << feather;
    EXPECT_TRUE(fast.source_frame == slow.source_frame) << "feather " << feather;
  }
}

// Interpolating pixel positions inside the fast-path blocks moves samples by
// far less than a pixel: the same cells, the same sources but on seams,
// colours within two levels at most, almost all within one (a rounding step).
TEST(Orthophoto, InterpolatedBlocksStayWithinAFractionOfAPixel) {
  const SmallFlight& f = GetSmallFlight();
  ortho::OrthoOptions opt;
  opt.keep_source_map = true;
  ortho::OrthoReport report;
  const ortho::OrthoImage fast = Build(f, opt, &report);
  opt.interpolate_blocks = false;
  const ortho::OrthoImage exact = Build(f, opt);
  ASSERT_EQ(fast.rgba.size(), exact.rgba.size());
  EXPECT_GT(report.cells_fast_path, report.cells_covered / 5);  // the path is exercised
  EXPECT_GT(report.cells_interpolated, report.cells_covered / 3);
  EXPECT_LT(SourceMismatches(fast, exact), report.cells_covered / 1000);
  size_t within_one = 0, colour = 0;
  int worst = 0;
  for (size_t i = 0; i < fast.rgba.size(); ++i) {
    const int d = std::abs(static_cast<int>(fast.rgba[i]) - static_cast<int>(exact.rgba[i]));
    if (i % 4 == 3) {
      EXPECT_EQ(d, 0) << "alpha differs at cell " << i / 4;
      continue;
    }
    ++colour;
    within_one += d <= 1;
    worst = std::max(worst, d);
  }
  EXPECT_GT(static_cast<double>(within_one) / colour, 0.999) << within_one << " of " << colour;
  EXPECT_LE(worst, 2);
  std::printf("interpolated blocks: %.5f of the colour samples within one level, worst %d\n",
              static_cast<double>(within_one) / colour, worst);
}

// Over terrain with kerbs (1 m steps every 6 m across the flight) the
// interpolation check sends the blocks that straddle a step to the exact
// path: some blocks fall back, and the interpolated ortho stays within a
// level of the exact one almost everywhere (same cells, same sources but on
// seams).
TEST(Orthophoto, InterpolationFallsBackToExactOverTerrainSteps) {
  const SmallFlight& f = GetSmallFlight();
  const terrain::Terrain& t = f.truth_terrain;
  std::vector<float> h = t.heights();
  const terrain::GridGeometry& g = t.geometry();
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c) {
      if (std::fmod(std::abs(g.CellX(c)), 6.0) < 3.0) h[g.Index(c, r)] += 1.0f;
    }
  }
  const terrain::Terrain kerbs(g, h);
  ortho::OrthoOptions opt;
  opt.keep_source_map = true;
  ortho::OrthoReport report;
  const ortho::OrthoImage fast = ortho::ComputeOrthophoto(f.Source(), f.sim.flight.cam.model,
                                                          f.sim.truth.world_from_cam, kerbs, f.frame, opt, &report);
  opt.interpolate_blocks = false;
  const ortho::OrthoImage exact = ortho::ComputeOrthophoto(f.Source(), f.sim.flight.cam.model,
                                                           f.sim.truth.world_from_cam, kerbs, f.frame, opt);
  ASSERT_EQ(fast.rgba.size(), exact.rgba.size());
  EXPECT_GT(report.blocks_exact_fallback, 10u);
  EXPECT_GT(report.cells_interpolated, report.cells_covered / 10);
  EXPECT_LT(SourceMismatches(fast, exact), report.cells_covered / 1000);
  size_t within_one = 0, colour = 0, alpha_differs = 0;
  int worst = 0;
  for (size_t i = 0; i < fast.rgba.size(); ++i) {
    const int d = std::abs(static_cast<int>(fast.rgba[i]) - static_cast<int>(exact.rgba[i]));
    if (i % 4 == 3) {
      alpha_differs += d != 0;
      continue;
    }
    ++colour;
    within_one += d <= 1;
    worst = std::max(worst, d);
  }
  EXPECT_EQ(alpha_differs, 0u);
  EXPECT_GT(static_cast<double>(within_one) / colour, 0.999) << within_one << " of " << colour;
  EXPECT_LE(worst, 1);
  std::printf("terrain steps: %zu blocks projected per cell, %.5f of the colour samples within one level, worst %d\n",
              report.blocks_exact_fallback, static_cast<double>(within_one) / colour, worst);
}

// Frames of flat, distinct colours (neighbours in a strip differ in blue
// and red, the two strips in green): every blend weight shows in the pixel,
// where rendered frames of the same ground would hide a weight error. The
// two-frame blocks near an image border ("faded": the seam's smoothstep
// times the better-scored frame's edge weight, per cell) against the full
// per-cell procedure: bit-identical with exact projections; interpolated,
// within a level or two (a weight error < 0.01) in every cell. With the
// default 16 px feather a faded block's better frame is nearly never within
// the feather of its border (the block needs the diagonal, ~16 px, to see
// every cell): it is the other frame that nears its border; a 48 px feather
// has blocks whose better frame fades out too.
TEST(Orthophoto, FadedPairBlocksBlendAsTheFullProcedure) {
  const SmallFlight& f = GetSmallFlight();
  const CameraModel& cam = f.sim.flight.cam.model;
  ortho::FrameSource flat;
  flat.num_frames = f.num_frames();
  flat.load = [&cam](size_t i) {
    const double b = i % 2 ? 230 : 25, g = (i / 8) % 2 ? 230 : 25, r = (i / 2) % 2 ? 230 : 25;
    return ortho::FrameImageFromMat(cv::Mat(cam.height, cam.width, CV_8UC3, cv::Scalar(b, g, r)));
  };
  auto build = [&](const ortho::OrthoOptions& opt, ortho::OrthoReport* report) {
    return ortho::ComputeOrthophoto(flat, cam, f.sim.truth.world_from_cam, f.truth_terrain, f.frame, opt, report);
  };
  for (double feather : {16.0, 48.0}) {
    ortho::OrthoOptions opt;
    opt.feather_px = feather;
    opt.keep_source_map = true;
    opt.interpolate_blocks = false;
    ortho::OrthoReport blocks_report, full_report, interp_report;
    const ortho::OrthoImage blocks = build(opt, &blocks_report);
    // The faded blocks are exercised, and are a part of the pair blocks.
    EXPECT_GT(blocks_report.cells_pair_faded, blocks_report.cells_covered / 100) << "feather " << feather;
    EXPECT_LT(blocks_report.cells_pair_faded, blocks_report.cells_pair_path) << "feather " << feather;
    opt.block_fast_path = false;
    const ortho::OrthoImage full = build(opt, &full_report);
    EXPECT_EQ(full_report.cells_pair_path + full_report.cells_pair_faded, 0u);
    EXPECT_TRUE(blocks.rgba == full.rgba) << "feather " << feather;
    EXPECT_TRUE(blocks.source_frame == full.source_frame) << "feather " << feather;
    opt.block_fast_path = true;
    opt.interpolate_blocks = true;
    const ortho::OrthoImage interp = build(opt, &interp_report);
    EXPECT_GT(interp_report.cells_pair_faded, interp_report.cells_covered / 100) << "feather " << feather;
    EXPECT_GT(interp_report.cells_interpolated, interp_report.cells_covered / 3) << "feather " << feather;
    ASSERT_EQ(interp.rgba.size(), full.rgba.size());
    // Blended cells (a colour between two frames') differ from the full
    // procedure only by the interpolation's weight error.
    size_t blended = 0, differ = 0;
    int worst = 0;
    for (size_t i = 0; i < full.rgba.size(); i += 4) {
      int d = 0;
      for (int ch = 0; ch < 4; ++ch) {
        d = std::max(d, std::abs(static_cast<int>(interp.rgba[i + ch]) - static_cast<int>(full.rgba[i + ch])));
      }
      const uint8_t* p = &full.rgba[i];
      blended += p[3] && ((p[0] > 40 && p[0] < 215) || (p[1] > 40 && p[1] < 215) || (p[2] > 40 && p[2] < 215));
      differ += d != 0;
      worst = std::max(worst, d);
    }
    EXPECT_GT(blended, full_report.cells_covered / 50) << "feather " << feather;  // seams and fades are there
    EXPECT_LE(worst, 2) << "feather " << feather;
    EXPECT_LT(SourceMismatches(interp, full), interp_report.cells_covered / 1000) << "feather " << feather;
    std::printf("flat frames, feather %.0f px: %.2f %% of the cells in faded pair blocks (%.2f %% pair), %zu blended, "
                "%zu differ when interpolated, worst %d\n",
                feather, 100.0 * interp_report.cells_pair_faded / interp_report.cells_covered,
                100.0 * interp_report.cells_pair_path / interp_report.cells_covered, blended, differ, worst);
  }
}

// A 40-frame straight strip of 160x90 noise images (cheap: no rendering)
// whose frame source counts the frames alive: `alive` goes up at each load
// and down when the last user of that frame lets go; `peak` is its maximum.
struct CountedNoiseStrip {
  sim::SimOptions options;
  sim::SimulatedFlight sim;
  std::vector<cv::Mat> frames;
  std::shared_ptr<std::atomic<int>> alive = std::make_shared<std::atomic<int>>(0);
  std::shared_ptr<std::atomic<int>> peak = std::make_shared<std::atomic<int>>(0);
  ortho::FrameSource source;

  // One strip of 40 frames by default; frames_per_strip < num_frames: a
  // lawnmower of several strips (diagonal: the road scene's field azimuth).
  explicit CountedNoiseStrip(int num_frames = 40, int frames_per_strip = 40, int width = 160) {
    options.width = width;
    options.height = width * 9 / 16;
    options.num_frames = num_frames;
    options.frames_per_strip = frames_per_strip;
    options.radar = false;
    options.seed = 5;
    sim = sim::Simulate(options);
    frames.resize(sim.truth.world_from_cam.size());
    for (size_t i = 0; i < frames.size(); ++i) {
      frames[i].create(options.height, options.width, CV_8UC3);
      cv::RNG rng(i + 1);
      rng.fill(frames[i], cv::RNG::UNIFORM, 20, 230);
    }
    source.num_frames = frames.size();
    source.load = [this, alive = alive, peak = peak](size_t i) {
      ortho::FrameImage img = ortho::FrameImageFromMat(frames.at(i));
      const int now = ++*alive;
      for (int p = *peak; now > p && !peak->compare_exchange_weak(p, now);) {
      }
      auto token = std::shared_ptr<void>(nullptr, [alive](void*) { --*alive; });
      auto owner = img.owner;
      img.owner = std::shared_ptr<const void>(new int(0), [owner, token](const int* p) { delete p; });
      return img;
    };
  }
  CountedNoiseStrip(const CountedNoiseStrip&) = delete;  // the loader holds `this`
  CountedNoiseStrip& operator=(const CountedNoiseStrip&) = delete;
};

// The frames are loaded on demand and released: on a 40-frame strip with a
// 3-frame cache, never more than the cache plus the frames of the tiles in
// flight are alive at once. (Cheap frames: noise images, no rendering.)
TEST(Orthophoto, KeepsOnlyABoundedWindowOfFramesAlive) {
  const CountedNoiseStrip strip;
  const sim::SimulatedFlight& s = strip.sim;
  const sim::SimOptions& o = strip.options;
  const std::vector<cv::Mat>& frames = strip.frames;
  const ortho::FrameSource& src = strip.source;
  const std::shared_ptr<std::atomic<int>>& alive = strip.alive;
  const std::shared_ptr<std::atomic<int>>& peak = strip.peak;
  ortho::OrthoOptions opt;
  opt.max_cached_frames = 3;
  opt.threads = 2;
  opt.tile_px = 32;                  // ~13 m at the 0.42 m GSD of 160 px frames
  opt.illumination.enabled = false;  // its reduced copies would count too
  ortho::OrthoReport report;
  ortho::ComputeOrthophoto(src, s.flight.cam.model, s.truth.world_from_cam, testing::TruthTerrain(s.truth),
                           LocalFrame(o.origin), opt, &report);
  EXPECT_EQ(alive->load(), 0);
  EXPECT_EQ(report.frames_used, frames.size());
  // A 13 m tile meets at most (38 m footprint + 13 m) / 8 m + 1 ~ 8 frames.
  EXPECT_LE(peak->load(), 3 + 2 * 8) << "loads " << report.frame_loads;
  EXPECT_GT(report.frame_loads, frames.size());
}

// The next band's first frames are decoded ahead only when the cache holds
// them beside the current band's: with a cache of exactly one band's frames
// nothing is decoded ahead (else prefetched frames would be evicted and
// decoded twice), every frame is still decoded once, the pixels are the same.
TEST(Orthophoto, DecodeAheadOnlyWhenTheCacheHoldsIt) {
  const SmallFlight& f = GetSmallFlight();
  ortho::OrthoOptions opt;
  opt.threads = 2;
  opt.tile_px = 64;  // several bands (64-row tiles: one chunk each)
  ortho::OrthoReport ahead;
  const ortho::OrthoImage a = Build(f, opt, &ahead);
  ASSERT_GT(ahead.height, 3 * opt.tile_px);
  EXPECT_GT(ahead.frames_alive_max, ahead.band_frames_max);  // decodes ahead with the default cache
  EXPECT_LE(ahead.frames_alive_max, static_cast<size_t>(opt.max_cached_frames));
  EXPECT_EQ(ahead.frame_loads, f.num_frames());
  opt.max_cached_frames = static_cast<int>(ahead.band_frames_max);
  ortho::OrthoReport tight;
  const ortho::OrthoImage b = Build(f, opt, &tight);
  EXPECT_EQ(tight.band_frames_max, ahead.band_frames_max);
  EXPECT_LE(tight.frames_alive_max, static_cast<size_t>(opt.max_cached_frames));
  EXPECT_EQ(tight.frame_loads, f.num_frames());
  EXPECT_TRUE(a.rgba == b.rgba);
  // Tiles of 128 rows (two chunks each) give the same pixels as 64-row
  // tiles only up to the map interpolation; chunking itself changes nothing:
  // 1 and 2 threads, any chunk interleaving, the same bytes.
  opt.max_cached_frames = 48;
  opt.tile_px = 128;
  const ortho::OrthoImage c2 = Build(f, opt);
  opt.threads = 1;
  const ortho::OrthoImage c1 = Build(f, opt);
  EXPECT_TRUE(c1.rgba == c2.rgba);
}

// BuildOrthophoto streams bands into the GeoTIFF: its full-resolution image
// is exactly ComputeOrthophoto's raster, with the overviews.
TEST(Orthophoto, StreamedGeoTiffEqualsTheInMemoryOrtho) {
  const SmallFlight& f = GetSmallFlight();
  ortho::OrthoOptions opt;
  opt.tile_px = 96;  // several bands, the last one partial
  ortho::OrthoReport mem_report;
  const ortho::OrthoImage mem = Build(f, opt, &mem_report);
  const std::string path = testing::MakeTempDir("ortho") + "/ortho.tif";
  const ortho::OrthoReport report = ortho::BuildOrthophoto(
      f.Source(), f.sim.flight.cam.model, f.sim.truth.world_from_cam, f.truth_terrain, f.frame, opt, path);
  ASSERT_GT(report.height, 2 * opt.tile_px);
  const io::GeoTiffRaster r = io::ReadGeoTiff(path);
  ASSERT_EQ(r.width, mem.width);
  ASSERT_EQ(r.height, mem.height);
  EXPECT_GT(r.num_overviews, 0);
  EXPECT_TRUE(r.uint8_pixels.size() == mem.rgba.size() &&
              std::equal(mem.rgba.begin(), mem.rgba.end(), r.uint8_pixels.begin()));
  EXPECT_EQ(report.cells_covered, mem_report.cells_covered);
  EXPECT_EQ(report.frame_loads, f.num_frames());  // the default cache holds a band's frames
  EXPECT_LE(report.band_frames_max, f.num_frames());
  EXPECT_GT(report.band_frames_max, 0u);
}

// With tile_px = 2 x the TIFF tile, BuildOrthophoto encodes the tiles inside
// its rendering loop (orthophoto.cc, step 4): the file must be byte for byte
// what the GeoTIFF writer makes of the in-memory ortho's rows (its own
// compression and overviews), with and without overviews, also with several
// bands and a partial last band and tile column.
TEST(Orthophoto, TilesEncodedWhileRenderingGiveTheWritersBytes) {
  const SmallFlight& f = GetSmallFlight();
  const std::string dir = testing::MakeTempDir("ortho");
  struct Case {
    int tile_px, tiff_tile, overview_levels;
  };
  for (const Case c : {Case{64, 32, -1}, Case{64, 32, 0}, Case{512, 256, -1}}) {
    SCOPED_TRACE("tile_px " + std::to_string(c.tile_px) + ", overviews " + std::to_string(c.overview_levels));
    ortho::OrthoOptions opt;
    opt.tile_px = c.tile_px;
    opt.tiff.tile_size_px = c.tiff_tile;
    opt.tiff.overview_levels = c.overview_levels;
    const ortho::OrthoImage mem = Build(f, opt);
    const std::string streamed = dir + "/streamed.tif", written = dir + "/written.tif";
    const ortho::OrthoReport report = ortho::BuildOrthophoto(
        f.Source(), f.sim.flight.cam.model, f.sim.truth.world_from_cam, f.truth_terrain, f.frame, opt, streamed);
    ASSERT_EQ(report.width, mem.width);
    if (c.tile_px == 64) {
      ASSERT_GT(report.height, 4 * c.tile_px);
      ASSERT_NE(report.height % c.tile_px, 0);  // a partial last band
      ASSERT_NE(report.width % c.tile_px, 0);   // and tile column
    }
    {
      io::GeoTiffStreamWriter w(written, mem.width, mem.height, 4, mem.geo, opt.tiff);
      w.AppendRows(mem.rgba.data(), mem.height);
      w.Finish();
    }
    const std::string a = ReadTextFile(streamed), b = ReadTextFile(written);  // binary-safe
    ASSERT_GT(a.size(), 10000u);
    EXPECT_TRUE(a == b) << a.size() << " vs " << b.size() << " bytes";
    EXPECT_EQ(io::ReadGeoTiff(streamed).num_overviews > 0, c.overview_levels != 0);
  }
}

// With the default cache every frame is decoded once and released after the
// last band it touches: never more frames alive than one band needs, a
// fraction of the strip.
TEST(Orthophoto, FramesAreDecodedOnceAndReleasedAfterTheirLastBand) {
  const CountedNoiseStrip strip;
  const sim::SimulatedFlight& s = strip.sim;
  const sim::SimOptions& o = strip.options;
  const std::vector<cv::Mat>& frames = strip.frames;
  const ortho::FrameSource& src = strip.source;
  const std::shared_ptr<std::atomic<int>>& alive = strip.alive;
  const std::shared_ptr<std::atomic<int>>& peak = strip.peak;
  ortho::OrthoOptions opt;
  opt.threads = 2;
  opt.tile_px = 32;
  opt.illumination.enabled = false;
  ortho::OrthoReport report;
  ortho::ComputeOrthophoto(src, s.flight.cam.model, s.truth.world_from_cam, testing::TruthTerrain(s.truth),
                           LocalFrame(o.origin), opt, &report);
  EXPECT_EQ(alive->load(), 0);
  EXPECT_EQ(report.frames_used, frames.size());
  EXPECT_EQ(report.frame_loads, frames.size());
  // Alive at once: one band's frames + the next band's first ones (decoded
  // ahead), never more than the cache holds.
  EXPECT_LE(static_cast<size_t>(peak->load()), report.frames_alive_max);
  EXPECT_GE(report.frames_alive_max, report.band_frames_max);
  EXPECT_LE(report.frames_alive_max, static_cast<size_t>(opt.max_cached_frames));
  EXPECT_LT(report.frames_alive_max, frames.size() / 2) << "peak " << peak->load();
  std::printf("band window %zu frames of %zu, %zu alive at once with the next band's, peak alive %d\n",
              report.band_frames_max, frames.size(), report.frames_alive_max, peak->load());
}

// The bytes of a file (empty if it cannot be read).
std::string FileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Strips that cross the bands (4 diagonal strips of the road scene's field
// azimuth): a band meets every strip and a frame spans several bands. The
// cache keeps the frames needed soonest (Belady, from the tiles' frame
// lists): a cache of frames_live_max (the most frames needed both at or
// before and at or after one tile) decodes every frame once, and a cache of
// half of it decodes far fewer times than the least-recently-used policy
// did (main before Belady: 626 loads of these 120 frames with 28; 299 now).
TEST(Orthophoto, TheFrameCacheEvictsTheFrameNeededLastAcrossStrips) {
  const CountedNoiseStrip strips(120, 30);
  const sim::SimulatedFlight& s = strips.sim;
  ortho::OrthoOptions opt;
  opt.threads = 1;
  opt.tile_px = 64;
  opt.illumination.enabled = false;
  opt.max_cached_frames = 1000;
  auto run = [&](ortho::OrthoReport* report) {
    return ortho::ComputeOrthophoto(strips.source, s.flight.cam.model, s.truth.world_from_cam,
                                    testing::TruthTerrain(s.truth), LocalFrame(strips.options.origin), opt,
                                    report);
  };
  ortho::OrthoReport all;
  const ortho::OrthoImage ref = run(&all);
  EXPECT_EQ(all.frames_used, strips.frames.size());
  EXPECT_EQ(all.frame_loads, all.frames_used);
  ASSERT_GT(all.frames_live_max, 0u);
  EXPECT_LE(all.frames_live_max, all.band_frames_max);
  EXPECT_LT(all.frames_live_max, all.frames_used / 2);
  opt.max_cached_frames = static_cast<int>(all.frames_live_max);
  *strips.peak = 0;
  ortho::OrthoReport live;
  const ortho::OrthoImage a = run(&live);
  EXPECT_EQ(live.frames_live_max, all.frames_live_max);
  EXPECT_EQ(live.frame_loads, live.frames_used);
  EXPECT_LE(strips.peak->load(), opt.max_cached_frames);
  EXPECT_TRUE(a.rgba == ref.rgba);
  opt.max_cached_frames = static_cast<int>(all.frames_live_max / 2);
  *strips.peak = 0;
  ortho::OrthoReport half;
  const ortho::OrthoImage b = run(&half);
  EXPECT_GT(half.frame_loads, half.frames_used);
  EXPECT_LE(half.frame_loads, 400u);  // LRU: 626
  EXPECT_TRUE(b.rgba == ref.rgba);
  // Two threads: the same pixels; each frame still once with the live
  // frames plus the frames of the other thread's tile.
  opt.threads = 2;
  opt.max_cached_frames = static_cast<int>(2 * all.frames_live_max);
  ortho::OrthoReport two;
  const ortho::OrthoImage c = run(&two);
  EXPECT_EQ(two.frame_loads, two.frames_used);
  EXPECT_TRUE(c.rgba == ref.rgba);
  std::printf("%zu frames, %zu per band, %zu live: loads %zu with a cache of %zu, %zu with %zu\n",
              all.frames_used, all.band_frames_max, all.frames_live_max, live.frame_loads, all.frames_live_max,
              half.frame_loads, all.frames_live_max / 2);
}

// Bands rendered in groups (TileRenderOrder) when the cache cannot hold a
// band's frames and a simulation of it decodes fewer so; the group's extra
// band buffers come out of the frame cache. Same pixels, and the same file
// bytes from the encoding loop (tile_px = 2 x the TIFF tile), as one band at
// a time. (480 px frames: a band buffer is ~2 frames, so a group pays off.)
TEST(Orthophoto, BandsRenderedInGroupsGiveTheSamePixelsAndFile) {
  const CountedNoiseStrip strips(120, 30, 480);
  const sim::SimulatedFlight& s = strips.sim;
  ortho::OrthoOptions opt;
  opt.threads = 2;
  opt.tile_px = 64;
  opt.tiff.tile_size_px = 32;
  opt.illumination.enabled = false;
  opt.max_cached_frames = 1000;
  const terrain::Terrain terrain = testing::TruthTerrain(s.truth);
  const LocalFrame frame(strips.options.origin);
  ortho::OrthoReport one;
  const ortho::OrthoImage ref =
      ortho::ComputeOrthophoto(strips.source, s.flight.cam.model, s.truth.world_from_cam, terrain, frame, opt, &one);
  EXPECT_EQ(one.band_group, 1);
  EXPECT_EQ(one.frame_loads, one.frames_used);
  const std::string dir = testing::MakeTempDir("ortho_groups");
  ortho::BuildOrthophoto(strips.source, s.flight.cam.model, s.truth.world_from_cam, terrain, frame, opt,
                         dir + "/one.tif");
  opt.max_cached_frames = 28;  // half a band's frames (57)
  ortho::OrthoReport grouped;
  const ortho::OrthoImage a = ortho::ComputeOrthophoto(strips.source, s.flight.cam.model, s.truth.world_from_cam,
                                                       terrain, frame, opt, &grouped);
  EXPECT_EQ(grouped.band_group, 2);
  EXPECT_LT(grouped.cache_frames, 28u);  // two more band buffers, ~2 frames each
  EXPECT_GE(grouped.cache_frames, 20u);
  EXPECT_LT(grouped.frame_loads_simulated, grouped.frame_loads_simulated_band);
  EXPECT_GT(grouped.frame_loads, grouped.frames_used);
  EXPECT_TRUE(a.rgba == ref.rgba);
  const ortho::OrthoReport built = ortho::BuildOrthophoto(strips.source, s.flight.cam.model, s.truth.world_from_cam,
                                                          terrain, frame, opt, dir + "/grouped.tif");
  EXPECT_EQ(built.band_group, 2);
  const std::string one_tif = FileBytes(dir + "/one.tif");
  EXPECT_GT(one_tif.size(), 10000u);
  EXPECT_TRUE(one_tif == FileBytes(dir + "/grouped.tif"));
  opt.threads = 1;
  opt.tiff.tile_size_px = 256;  // rows to the writer (AppendRows), not encoded tiles
  const ortho::OrthoReport rows = ortho::BuildOrthophoto(strips.source, s.flight.cam.model, s.truth.world_from_cam,
                                                         terrain, frame, opt, dir + "/rows.tif");
  EXPECT_EQ(rows.band_group, 2);
  opt.max_cached_frames = 1000;
  ortho::BuildOrthophoto(strips.source, s.flight.cam.model, s.truth.world_from_cam, terrain, frame, opt,
                         dir + "/rows_one.tif");
  const std::string rows_tif = FileBytes(dir + "/rows.tif");
  EXPECT_GT(rows_tif.size(), 10000u);
  EXPECT_TRUE(rows_tif == FileBytes(dir + "/rows_one.tif"));
}

// Masked pixels (landing gear in view) are never sampled: the frames are
// painted magenta there, a colour the scene does not have.
TEST(Orthophoto, CameraMaskIsHonoured) {
  const SmallFlight& f = GetSmallFlight();
  const CameraModel& cam = f.sim.flight.cam.model;
  const cv::Rect band(cam.width / 2 - 40, 0, 80, cam.height);  // a vertical band in the middle
  auto painted = std::make_shared<std::vector<cv::Mat>>();
  for (const cv::Mat& m : f.Frames()) {
    painted->push_back(m.clone());
    painted->back()(band).setTo(cv::Scalar(255, 0, 255));
  }
  ortho::FrameSource src;
  src.num_frames = f.num_frames();
  src.load = [painted](size_t i) { return ortho::FrameImageFromMat(painted->at(i)); };
  auto mask = std::make_shared<cv::Mat>(cam.height, cam.width, CV_8UC1, cv::Scalar(255));
  (*mask)(band).setTo(0);
  auto count_magenta = [](const ortho::OrthoImage& img) {
    size_t n = 0;
    for (size_t i = 0; i < img.rgba.size(); i += 4) {
      n += img.rgba[i + 3] && img.rgba[i] > 150 && img.rgba[i + 1] < 60 && img.rgba[i + 2] > 150;
    }
    return n;
  };
  ortho::OrthoOptions opt;
  ortho::OrthoReport unmasked_report;
  const ortho::OrthoImage unmasked = ortho::ComputeOrthophoto(
      src, cam, f.sim.truth.world_from_cam, f.truth_terrain, f.frame, opt, &unmasked_report);
  src.mask = ortho::FrameImageFromMat(*mask);
  ortho::OrthoReport report;
  const ortho::OrthoImage masked =
      ortho::ComputeOrthophoto(src, cam, f.sim.truth.world_from_cam, f.truth_terrain, f.frame, opt, &report);
  EXPECT_GT(count_magenta(unmasked), 10000u);  // the band is where the best view is
  EXPECT_EQ(count_magenta(masked), 0u);
  // The neighbours fill in (coverage of the grid, which the tile lattice pads).
  EXPECT_GT(report.coverage, 0.95 * unmasked_report.coverage) << unmasked_report.coverage;
  // The illumination solve does not see the paint either: the gains are right.
  double worst = 0, mean = 0;
  for (size_t i = 0; i < f.num_frames(); ++i) {
    mean += std::log(report.illumination.gain[i] / f.sim.truth.frame_exposure_gain[i]) / f.num_frames();
  }
  for (size_t i = 0; i < f.num_frames(); ++i) {
    worst = std::max(
        worst, std::abs(std::log(report.illumination.gain[i] / f.sim.truth.frame_exposure_gain[i]) - mean));
  }
  EXPECT_LT(worst, 0.015);
}

TEST(Orthophoto, SkipsFramesWithoutAPose) {
  const SmallFlight& f = GetSmallFlight();
  std::vector<Rigid3d> poses = f.sim.truth.world_from_cam;
  poses[5].translation = Eigen::Vector3d::Constant(std::nan(""));
  ortho::OrthoReport report;
  const ortho::OrthoImage img = Build(f, {}, &report, &poses);
  EXPECT_EQ(report.frames_skipped, 1u);
  EXPECT_EQ(report.frames_used, f.num_frames() - 1);
  // Its neighbours cover for it (8 m trigger distance, 38 m footprints).
  const ortho::MapProjection proj(f.frame, 0);
  const ortho::CoverageResult c =
      ortho::EvaluateCoverage(img, proj, *f.sim.scene, f.sim.flight.cam.model, f.sim.truth.world_from_cam, 3);
  EXPECT_GE(c.fraction, 0.98);
}

// At 3x the native GSD the anti-aliasing blur brings the ortho closer to
// the truth texture prefiltered for that GSD.
TEST(Orthophoto, PreBlurReducesAliasingAtCoarseGsd) {
  const SmallFlight& f = GetSmallFlight();
  ortho::OrthoOptions opt;
  opt.gsd_m = 0.42;
  ortho::OrthoReport with_report;
  const ortho::OrthoImage with = Build(f, opt, &with_report);
  opt.pre_blur = false;
  ortho::OrthoReport without_report;
  const ortho::OrthoImage without = Build(f, opt, &without_report);
  EXPECT_EQ(with_report.frames_blurred, f.num_frames());
  EXPECT_EQ(without_report.frames_blurred, 0u);
  const ortho::MapProjection proj(f.frame, 0);
  const std::vector<float> truth =
      ortho::RenderTruthGrey(with, proj, *f.sim.scene, 0, 0, with.width, with.height);
  // Relative RMS difference to the truth after a global gain fit.
  auto error = [&](const ortho::OrthoImage& img) {
    const std::vector<float> g = ortho::OrthoLinearGrey(img);
    double st = 0, so = 0, n = 0;
    for (size_t i = 0; i < g.size(); ++i) {
      if (std::isnan(g[i])) continue;
      st += truth[i];
      so += g[i];
      ++n;
    }
    const double k = st / so;
    double e2 = 0;
    for (size_t i = 0; i < g.size(); ++i) {
      if (!std::isnan(g[i])) e2 += (k * g[i] - truth[i]) * (k * g[i] - truth[i]);
    }
    return std::sqrt(e2 / n) / (st / n);
  };
  const double e_with = error(with), e_without = error(without);
  EXPECT_LT(e_with, 0.9 * e_without) << e_with << " vs " << e_without;
}

// Another UTM zone (GeographicLib; the origin at 7.6 E is in zone 32, 31 is
// the one west of it) and a non-UTM CRS (PROJ): the ortho is georeferenced
// in that CRS as well as in the origin's zone.
TEST(Orthophoto, OtherProjectedCrs) {
  const SmallFlight& f = GetSmallFlight();
  for (int epsg : {32631, 3857}) {
    ortho::OrthoOptions opt;
    opt.epsg = epsg;
    if (epsg == 3857) opt.gsd_m = 0.2;  // web mercator metres are 1/cos(lat) = 1.41 ground metres
    ortho::OrthoReport report;
    const ortho::OrthoImage img = Build(f, opt, &report);
    EXPECT_EQ(img.geo.epsg, epsg);
    const ortho::MapProjection proj(f.frame, epsg);
    const ortho::GeolocationResult g = ortho::EvaluateGeolocation(img, proj, *f.sim.scene, {});
    EXPECT_GE(g.patches_used, 20u) << epsg;
    EXPECT_LT(g.rms_px, 0.2) << epsg;
  }
}

TEST(Orthophoto, RejectsBadOptionsAndInputs) {
  const SmallFlight& f = GetSmallFlight();
  const CameraModel& cam = f.sim.flight.cam.model;
  auto build = [&](const ortho::OrthoOptions& o) {
    return ortho::ComputeOrthophoto(f.Source(), cam, f.sim.truth.world_from_cam, f.truth_terrain, f.frame, o);
  };
  for (auto mutate : std::vector<std::function<void(ortho::OrthoOptions*)>>{
           [](ortho::OrthoOptions* o) { o->tile_px = 0; }, [](ortho::OrthoOptions* o) { o->gsd_m = -1; },
           [](ortho::OrthoOptions* o) { o->feather_px = std::nan(""); },
           [](ortho::OrthoOptions* o) { o->min_view_cos = 0; },
           [](ortho::OrthoOptions* o) { o->max_cached_frames = 0; },
           [](ortho::OrthoOptions* o) { o->tiff.deflate_level = 12; },
           [](ortho::OrthoOptions* o) { o->illumination.irls_iterations = 0; },
           [](ortho::OrthoOptions* o) { o->epsg = 4326; },   // geographic, not projected
           [](ortho::OrthoOptions* o) { o->epsg = 32637; },  // a UTM zone 30 deg east of the flight
           [](ortho::OrthoOptions* o) { o->gsd_m = 1e-3; },  // grid far above max_output_pixels
       }) {
    ortho::OrthoOptions o;
    o.max_output_pixels = 50000000;
    mutate(&o);
    EXPECT_THROW(build(o), OptionsError);
  }
  // Pose count, empty terrain, camera.
  std::vector<Rigid3d> fewer(f.sim.truth.world_from_cam.begin(), f.sim.truth.world_from_cam.end() - 1);
  EXPECT_THROW(ortho::ComputeOrthophoto(f.Source(), cam, fewer, f.truth_terrain, f.frame, {}), OptionsError);
  EXPECT_THROW(
      ortho::ComputeOrthophoto(f.Source(), cam, f.sim.truth.world_from_cam, terrain::Terrain(), f.frame, {}),
      OptionsError);
  CameraModel bad = cam;
  bad.fx = 0;
  EXPECT_THROW(
      ortho::ComputeOrthophoto(f.Source(), bad, f.sim.truth.world_from_cam, f.truth_terrain, f.frame, {}),
      OptionsError);
  // Every pose skipped (looking up).
  std::vector<Rigid3d> up = f.sim.truth.world_from_cam;
  for (Rigid3d& p : up) p.rotation = Eigen::Quaterniond::Identity();  // camera z = world up
  try {
    ortho::ComputeOrthophoto(f.Source(), cam, up, f.truth_terrain, f.frame, {});
    ADD_FAILURE() << "no throw";
  } catch (const OptionsError& e) {
    EXPECT_THAT(e.what(), HasSubstr("no frame has a usable pose"));
  }
}

TEST(Orthophoto, FrameLoaderErrorsPropagateWithTheFrame) {
  const SmallFlight& f = GetSmallFlight();
  const CameraModel& cam = f.sim.flight.cam.model;
  ortho::FrameSource wrong_size = f.Source();
  wrong_size.load = [&f](size_t i) {
    cv::Mat half;
    cv::Mat(f.Frames().at(i), cv::Rect(0, 0, 100, 100)).copyTo(half);
    return ortho::FrameImageFromMat(half);
  };
  ortho::OrthoOptions opt;
  opt.illumination.enabled = false;
  try {
    ortho::ComputeOrthophoto(wrong_size, cam, f.sim.truth.world_from_cam, f.truth_terrain, f.frame, opt);
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("frame "));
    EXPECT_THAT(e.what(), HasSubstr("image is 100x100, the camera model says 480x270"));
  }
  ortho::FrameSource throwing = f.Source();
  throwing.load = [](size_t i) -> ortho::FrameImage {
    if (i == 7) throw InputError("cam0/data/7.jpg", 0, "cannot decode the frame image");
    return ortho::FrameImage();
  };
  try {
    ortho::ComputeOrthophoto(throwing, cam, f.sim.truth.world_from_cam, f.truth_terrain, f.frame, opt);
    ADD_FAILURE() << "no throw";
  } catch (const InputError& e) {
    // Either frame 7's error or the empty image of another frame, whichever a thread met first.
    EXPECT_THAT(e.what(), ::testing::AnyOf(HasSubstr("7.jpg"), HasSubstr("the loader returned no image")));
  }
}

// A frame source that fails from some load on (a preview cancelled by
// Finish(), a disk that went away) while BuildOrthophoto encodes tiles in
// its rendering loop: the exception must leave BuildOrthophoto only after
// the sink thread (writing the previous band's tiles, reading that band's
// level-1 pixels) has stopped, not free those buffers under it. Before
// session 8 the encodings were declared after the sink's future, so the
// unwinding freed them first: the stream's preview crashed once in
// io::DownsampleUint8Strided reading an unmapped huge page. Every load from
// the K-th on throws at once, so the rethrow follows the previous band's
// hand-over to the sink within microseconds; over many runs at different K
// the old order crashed (SIGSEGV). No output file, no temporary is left.
TEST(Orthophoto, AFailingFrameSourceStopsTheEncodingSinkFirst) {
  const SmallFlight& f = GetSmallFlight();
  const std::string dir = testing::MakeTempDir("ortho_failing_source");
  ortho::OrthoOptions opt;
  opt.tile_px = 64;  // tiles encoded in the rendering loop (2 x the TIFF tile)
  opt.tiff.tile_size_px = 32;
  opt.threads = 2;
  opt.max_cached_frames = 2;  // frames loaded again band after band: loads in every band
  const std::string path = dir + "/ortho.tif";
  const ortho::OrthoReport full = ortho::BuildOrthophoto(
      f.Source(), f.sim.flight.cam.model, f.sim.truth.world_from_cam, f.truth_terrain, f.frame, opt, path);
  ASSERT_GT(full.height, 6 * opt.tile_px);
  ASSERT_GT(full.frame_loads, 3 * f.num_frames());
  std::filesystem::remove(path);
  int failures = 0;
  // (The number of loads varies a little with the threads' timing: the
  // cutoffs stay in the first half.)
  for (size_t k = 2; k < full.frame_loads / 2; k += std::max<size_t>(1, full.frame_loads / 80)) {
    std::atomic<size_t> loads{0};
    ortho::FrameSource failing = f.Source();
    const auto load = failing.load;
    failing.load = [&loads, load, k](size_t i) {
      if (loads++ >= k) throw std::runtime_error("source gone");
      return load(i);
    };
    bool threw = false;
    try {
      ortho::BuildOrthophoto(failing, f.sim.flight.cam.model, f.sim.truth.world_from_cam, f.truth_terrain, f.frame,
                             opt, path);
    } catch (const std::exception& e) {
      threw = true;
      EXPECT_THAT(e.what(), HasSubstr("source gone"));
    }
    if (threw) {
      ++failures;
      EXPECT_FALSE(std::filesystem::exists(path)) << "a failed run left " << path;
    } else {
      // A run that needed fewer loads than k (the count varies with the
      // threads' timing) succeeds: then it never reached the failing load.
      EXPECT_LE(loads.load(), k) << "load " << k << " failed, yet no throw";
      std::filesystem::remove(path);
    }
  }
  EXPECT_GE(failures, 25);
  for (const auto& entry : std::filesystem::directory_iterator(dir)) ADD_FAILURE() << "left behind: " << entry.path();
}

TEST(Orthophoto, EstimateGsdIsTheMedianPixelFootprint) {
  const SmallFlight& f = GetSmallFlight();
  const double gsd = ortho::EstimateGsd(f.sim.flight.cam.model, f.sim.truth.world_from_cam, f.truth_terrain);
  // At the principal point the footprint is the height above ground / fx; off
  // axis it grows (range and incidence), so the median is a little larger.
  const Eigen::Vector3d c = f.sim.truth.world_from_cam[0].translation;
  const double nadir = (c.z() - f.truth_terrain.Height(c.x(), c.y())) / f.sim.flight.cam.model.fx;
  EXPECT_GT(gsd, nadir);
  EXPECT_LT(gsd, 1.15 * nadir);
  std::vector<Rigid3d> none(3);
  for (Rigid3d& p : none) p.translation = Eigen::Vector3d::Constant(std::nan(""));
  EXPECT_TRUE(std::isnan(ortho::EstimateGsd(f.sim.flight.cam.model, none, f.truth_terrain)));
}

}  // namespace
}  // namespace orthofuse
