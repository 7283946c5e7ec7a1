// The ortho tile cache (tile_cache.h) on the small rendered flight, with
// small processing tiles (64 px, TIFF tiles of 32) so the grid has dozens.
#include "orthofuse/ortho/tile_cache.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include "ortho/ortho_fixture.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/evaluate.h"
#include "orthofuse/ortho/orthophoto.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using testing::GetSmallFlight;
using testing::SmallFlight;

ortho::OrthoOptions SmallTiles() {
  ortho::OrthoOptions opt;
  opt.tile_px = 64;
  opt.tiff.tile_size_px = 32;
  return opt;
}

std::vector<uint8_t> FileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// The first `count` frames of the flight as their own source (a flight
// that has not yet flown the rest).
ortho::FrameSource FirstFrames(const SmallFlight& f, size_t count) {
  ortho::FrameSource s = f.Source();
  s.num_frames = count;
  return s;
}

ortho::OrthoReport Build(const SmallFlight& f, const ortho::OrthoOptions& opt, const std::string& path,
                         const std::vector<Rigid3d>& poses, size_t count = 0) {
  if (count == 0) count = poses.size();
  const std::vector<Rigid3d> first(poses.begin(), poses.begin() + count);
  return ortho::BuildOrthophoto(FirstFrames(f, count), f.sim.flight.cam.model, first, f.truth_terrain,
                                f.frame, opt, path);
}

std::vector<Rigid3d> Shifted(std::vector<Rigid3d> poses, double metres, size_t only = SIZE_MAX) {
  for (size_t i = 0; i < poses.size(); ++i) {
    if (only != SIZE_MAX && i != only) continue;
    // A different direction per frame, as a pose refinement would move them.
    const double a = 2.399963 * i;
    poses[i].translation += Eigen::Vector3d(std::cos(a), std::sin(a), 0.3) * metres;
  }
  return poses;
}

// (a) A cache filled by a run gives, on the same inputs, every tile from the
// cache and the same file bytes as a run without a cache.
TEST(OrthoTileCache, SameInputsReuseEveryTileAndGiveTheSameBytes) {
  const SmallFlight& f = GetSmallFlight();
  const std::string dir = testing::MakeTempDir("tilecache");
  const std::vector<Rigid3d>& poses = f.sim.truth.world_from_cam;
  ortho::OrthoOptions plain = SmallTiles();
  const ortho::OrthoReport cold = Build(f, plain, dir + "/cold.tif", poses);
  ortho::OrthoTileCache cache;
  ortho::OrthoOptions opt = plain;
  opt.tile_cache = &cache;
  const ortho::OrthoReport fill = Build(f, opt, dir + "/fill.tif", poses);
  EXPECT_EQ(fill.tiles_reused, 0u);
  EXPECT_EQ(fill.tiles_rendered, cold.tiles_processed);
  EXPECT_GT(fill.tiles_rendered, 20u);
  EXPECT_EQ(cache.num_tiles(), fill.tiles_rendered);
  EXPECT_GT(fill.cache_bytes, 0u);
  const ortho::OrthoReport warm = Build(f, opt, dir + "/warm.tif", poses);
  EXPECT_EQ(warm.tiles_rendered, 0u);
  EXPECT_EQ(warm.tiles_reused, cold.tiles_processed);
  EXPECT_EQ(warm.frame_loads, 0u);  // no frame decoded
  EXPECT_EQ(warm.cells_covered, cold.cells_covered);
  EXPECT_NEAR(warm.cache_gain_gauge, 1.0, 1e-9);
  // Every level's pixels first (says which differs), then the bytes.
  const io::GeoTiffRaster c0 = io::ReadGeoTiff(dir + "/cold.tif");
  for (int level = 0; level <= c0.num_overviews; ++level) {
    const int side = level == 0 ? 0 : (std::max(c0.width, c0.height) >> level);
    const io::GeoTiffRaster c = io::ReadGeoTiff(dir + "/cold.tif", side);
    const io::GeoTiffRaster w = io::ReadGeoTiff(dir + "/warm.tif", side);
    EXPECT_EQ(c.overview, w.overview);
    EXPECT_TRUE(c.uint8_pixels == w.uint8_pixels) << "level " << level;
  }
  const std::vector<uint8_t> a = FileBytes(dir + "/cold.tif");
  ASSERT_GT(a.size(), 1000u);
  EXPECT_TRUE(a == FileBytes(dir + "/fill.tif"));
  EXPECT_TRUE(a == FileBytes(dir + "/warm.tif"));
}

// (b) Poses moved well below the tolerance: every tile reused, and the file
// within a level or two of a cold render with the moved poses.
TEST(OrthoTileCache, SmallPoseChangesReuseTilesWithinAFewLevels) {
  const SmallFlight& f = GetSmallFlight();
  const std::string dir = testing::MakeTempDir("tilecache");
  ortho::OrthoTileCache cache;
  ortho::OrthoOptions opt = SmallTiles();
  opt.tile_cache = &cache;
  const ortho::OrthoReport fill = Build(f, opt, dir + "/fill.tif", f.sim.truth.world_from_cam);
  const std::vector<Rigid3d> moved = Shifted(f.sim.truth.world_from_cam, 0.05 * fill.gsd_m);
  const ortho::OrthoReport warm = Build(f, opt, dir + "/warm.tif", moved);
  EXPECT_EQ(warm.tiles_rendered, 0u);
  EXPECT_EQ(warm.tiles_reused, fill.tiles_rendered);
  EXPECT_EQ(warm.frame_loads, 0u);
  // All reused: the file is the cached one, and it differs from a cold
  // render with the moved poses by what a 0.05 GSD shift of sharp 14 cm
  // pixels does (measured: 99.6 % within 2 levels, mean 0.43, max 9).
  EXPECT_TRUE(FileBytes(dir + "/warm.tif") == FileBytes(dir + "/fill.tif"));
  ortho::OrthoOptions plain = SmallTiles();
  Build(f, plain, dir + "/cold.tif", moved);
  const ortho::RgbaDifference d =
      ortho::CompareRgba(io::ReadGeoTiff(dir + "/warm.tif"), io::ReadGeoTiff(dir + "/cold.tif"));
  ASSERT_GT(d.covered, 100000u);
  EXPECT_GE(d.within2, 0.99 * d.covered) << "max " << d.max << " mean " << d.mean_max;
  EXPECT_LT(d.mean_max, 0.6);
  EXPECT_LE(d.max, 16);
  EXPECT_LT(d.alpha_mismatch, 0.001 * d.covered);
}

// (c) One frame moved beyond the tolerance, or a frame added: exactly the
// tiles that frame touches are rendered again, the others reused.
TEST(OrthoTileCache, MovedOrAddedFrameRendersExactlyItsTiles) {
  const SmallFlight& f = GetSmallFlight();
  const std::string dir = testing::MakeTempDir("tilecache");
  const std::vector<Rigid3d>& poses = f.sim.truth.world_from_cam;
  const size_t n = poses.size();
  const int kMoved = 0;  // the first frame of the first strip: its tiles do not need every frame
  {
    ortho::OrthoTileCache cache;
    ortho::OrthoOptions opt = SmallTiles();
    opt.tile_cache = &cache;
    const ortho::OrthoReport fill = Build(f, opt, dir + "/fill.tif", poses);
    const size_t touched = cache.TilesTouchedBy(kMoved);
    ASSERT_GT(touched, 3u);
    ASSERT_LT(touched, fill.tiles_rendered / 2);
    // The frames those tiles need: the only ones decoded.
    std::vector<char> needed(n, 0);
    for (const std::vector<int>& frames : cache.TileFrameLists()) {
      if (std::find(frames.begin(), frames.end(), kMoved) == frames.end()) continue;
      for (int i : frames) needed[i] = 1;
    }
    const ortho::OrthoReport moved =
        Build(f, opt, dir + "/moved.tif", Shifted(poses, 1.0 * fill.gsd_m, kMoved));
    EXPECT_EQ(moved.tiles_rendered, touched);
    EXPECT_EQ(moved.tiles_reused, fill.tiles_rendered - touched);
    EXPECT_EQ(moved.frame_loads, static_cast<size_t>(std::count(needed.begin(), needed.end(), 1)));
    EXPECT_LT(moved.frame_loads, n);
  }
  {
    // The last frame flown after the cache was filled.
    ortho::OrthoTileCache cache;
    ortho::OrthoOptions opt = SmallTiles();
    opt.tile_cache = &cache;
    const ortho::OrthoReport fill = Build(f, opt, dir + "/fill.tif", poses, n - 1);
    const ortho::OrthoReport all = Build(f, opt, dir + "/all.tif", poses);
    const size_t touched = cache.TilesTouchedBy(static_cast<int>(n - 1));
    ASSERT_GT(touched, 3u);
    EXPECT_EQ(all.tiles_rendered, touched);
    EXPECT_EQ(all.tiles_reused + all.tiles_rendered, all.tiles_processed);
    EXPECT_GT(all.tiles_reused, fill.tiles_rendered / 2);
  }
}

// (d) A flight that grows: the cache filled from its first 70 %, the final
// run on all of it has the batch run's grid, most tiles reused, and pixels
// close to the batch (cold) render.
TEST(OrthoTileCache, GrowingFlightKeepsTheBatchGridAndReusesMostTiles) {
  const SmallFlight& f = GetSmallFlight();
  const std::string dir = testing::MakeTempDir("tilecache");
  const std::vector<Rigid3d>& poses = f.sim.truth.world_from_cam;
  const size_t part = (poses.size() * 7 + 5) / 10;
  ortho::OrthoTileCache cache;
  ortho::OrthoOptions opt = SmallTiles();
  opt.tile_cache = &cache;
  const ortho::OrthoReport early = Build(f, opt, dir + "/early.tif", poses, part);
  const ortho::OrthoReport final_run = Build(f, opt, dir + "/final.tif", poses);
  ortho::OrthoOptions plain = SmallTiles();
  const ortho::OrthoReport cold = Build(f, plain, dir + "/cold.tif", poses);
  EXPECT_EQ(final_run.gsd_m, cold.gsd_m);
  EXPECT_EQ(final_run.geo.x_min_m, cold.geo.x_min_m);
  EXPECT_EQ(final_run.geo.y_max_m, cold.geo.y_max_m);
  EXPECT_EQ(final_run.width, cold.width);
  EXPECT_EQ(final_run.height, cold.height);
  // Rendered again: exactly the tiles that a frame flown later touches.
  size_t touched_by_new = 0;
  for (const std::vector<int>& frames : cache.TileFrameLists())
    touched_by_new += frames.back() >= static_cast<int>(part);  // (sorted)
  EXPECT_EQ(final_run.tiles_rendered, touched_by_new);
  EXPECT_GT(final_run.tiles_reused, early.tiles_rendered / 3);
  EXPECT_EQ(final_run.tiles_reused + final_run.tiles_rendered, cold.tiles_processed);
  const ortho::RgbaDifference d =
      ortho::CompareRgba(io::ReadGeoTiff(dir + "/final.tif"), io::ReadGeoTiff(dir + "/cold.tif"));
  ASSERT_GT(d.covered, 100000u);
  // The mosaic keeps the cached tiles' exposure (the gain gauge), a global
  // factor within a percent or so of the batch run's.
  EXPECT_NEAR(final_run.cache_gain_gauge, 1.0, 0.02);
  EXPECT_GE(d.within2, 0.999 * d.covered)
      << "max " << d.max << " mean " << d.mean_max << " gauge " << final_run.cache_gain_gauge;
  EXPECT_EQ(d.alpha_mismatch, 0u);
}

// (e) The grid's corners lie on the global lattice of processing tiles, so a
// flight and its first half share it.
TEST(OrthoTileCache, BatchGridsOfAFlightAndItsFirstHalfShareTheLattice) {
  const SmallFlight& f = GetSmallFlight();
  const std::string dir = testing::MakeTempDir("tilecache");
  const std::vector<Rigid3d>& poses = f.sim.truth.world_from_cam;
  ortho::OrthoOptions opt = SmallTiles();
  const ortho::OrthoReport all = Build(f, opt, dir + "/all.tif", poses);
  const ortho::OrthoReport half = Build(f, opt, dir + "/half.tif", poses, poses.size() / 2);
  ASSERT_EQ(all.gsd_m, half.gsd_m);
  const double lattice = opt.tile_px * all.gsd_m;
  for (const ortho::OrthoReport* r : {&all, &half}) {
    const double ix = r->geo.x_min_m / lattice, iy = r->geo.y_max_m / lattice;
    EXPECT_NEAR(ix, std::round(ix), 1e-9);
    EXPECT_NEAR(iy, std::round(iy), 1e-9);
  }
  EXPECT_LT(half.width * half.height, all.width * all.height);
  // The quantised native GSD: 2^(k / 16) m.
  EXPECT_NEAR(16 * std::log2(all.gsd_m), std::round(16 * std::log2(all.gsd_m)), 1e-9);
}

// UpdateOrthoTileCache during the flight: only the tiles that settled frames
// alone touch are rendered; unsettled frames are never decoded; the final
// run reuses those tiles.
TEST(OrthoTileCache, UpdateRendersOnlySettledTilesAndTheFinalRunReusesThem) {
  const SmallFlight& f = GetSmallFlight();
  const std::string dir = testing::MakeTempDir("tilecache");
  const std::vector<Rigid3d>& poses = f.sim.truth.world_from_cam;
  const size_t n = poses.size();
  std::vector<std::atomic<int>> loads(n);
  for (auto& l : loads) l = 0;
  ortho::FrameSource src = f.Source();
  src.load = [&f, &loads](size_t i) {
    ++loads[i];
    return ortho::FrameImageFromMat(f.Frames().at(i));
  };
  std::vector<bool> settled(n, false);
  for (size_t i = 0; i < n / 2; ++i) settled[i] = true;  // the first strip
  ortho::OrthoTileCache cache;
  ortho::OrthoOptions opt = SmallTiles();
  const ortho::OrthoReport up = ortho::UpdateOrthoTileCache(src, f.sim.flight.cam.model, poses,
                                                            f.truth_terrain, f.frame, opt, settled, &cache);
  EXPECT_GT(up.tiles_rendered, 5u);
  EXPECT_GT(up.tiles_skipped, 5u);
  EXPECT_EQ(up.tiles_reused, 0u);
  EXPECT_EQ(cache.num_tiles(), up.tiles_rendered);
  for (size_t i = n / 2; i < n; ++i) EXPECT_EQ(loads[i].load(), 0) << "unsettled frame " << i << " decoded";
  // Again: nothing new to render.
  const ortho::OrthoReport again = ortho::UpdateOrthoTileCache(
      src, f.sim.flight.cam.model, poses, f.truth_terrain, f.frame, opt, settled, &cache);
  EXPECT_EQ(again.tiles_rendered, 0u);
  EXPECT_EQ(again.tiles_reused, up.tiles_rendered);
  EXPECT_EQ(again.frame_loads, 0u);
  // The final ortho reuses them (gains re-gauged to the cached tiles).
  opt.tile_cache = &cache;
  const ortho::OrthoReport fin = ortho::BuildOrthophoto(src, f.sim.flight.cam.model, poses, f.truth_terrain,
                                                        f.frame, opt, dir + "/final.tif");
  EXPECT_GT(fin.tiles_reused, up.tiles_rendered / 2);
  EXPECT_EQ(fin.tiles_reused + fin.tiles_rendered, fin.tiles_processed);
  EXPECT_THROW(ortho::UpdateOrthoTileCache(src, f.sim.flight.cam.model, poses, f.truth_terrain, f.frame, opt,
                                           std::vector<bool>(n - 1, true), &cache),
               std::exception);
}

TEST(OrthoTileCache, RejectsATileSizeThatDoesNotPairWithTheTiffTiles) {
  const SmallFlight& f = GetSmallFlight();
  ortho::OrthoTileCache cache;
  ortho::OrthoOptions opt = SmallTiles();
  opt.tile_cache = &cache;
  opt.tile_px = 96;
  EXPECT_NE(opt.Validate().find("tile_px"), std::string::npos);
  EXPECT_THROW(Build(f, opt, testing::MakeTempDir("tilecache") + "/x.tif", f.sim.truth.world_from_cam),
               std::exception);
}

}  // namespace
}  // namespace orthofuse
