// The streaming preview: IncrementalPreview (what the stream's preview worker
// runs) against from-scratch previews of the same flight: pixels within a few
// DN, later previews rendering only the tiles new frames touch, the kept radar
// DTM against the DTM of all scans, determinism, and errors.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "orthofuse/api/preview.h"
#include "orthofuse/api/replay.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/evaluate.h"
#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/util/text.h"
#include "testing/synthetic_flight.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

// The flight as a stream holds it once its first n frames are pushed: the
// samples and radar scans up to 50 ms after frame n - 1.
Flight FlightUntilFrame(const Flight& f, size_t n) {
  Flight g = f;
  const int64_t t = f.cam.frames[n - 1].t_ns + 50000000;
  g.cam.frames.resize(n);
  const auto cut = [t](auto& v) {
    v.erase(std::remove_if(v.begin(), v.end(), [t](const auto& s) { return s.t_ns > t; }), v.end());
  };
  cut(g.imu.samples);
  cut(g.gnss.samples);
  if (g.radar) {
    cut(g.radar->scans);
    g.radar->points.resize(g.radar->scans.empty() ? 0 : g.radar->scans.back().end);
  }
  return g;
}

// The two rasters cut to the cells of their grids' common extent (same GSD
// and CRS; the grids' corners lie on lattices of whole pixels).
std::pair<io::GeoTiffRaster, io::GeoTiffRaster> CommonExtent(const io::GeoTiffRaster& a,
                                                             const io::GeoTiffRaster& b) {
  const double px = a.geo.pixel_size_m;
  const int ax = 0, ay = 0;
  const int bx = static_cast<int>(std::lround((b.geo.x_min_m - a.geo.x_min_m) / px));
  const int by = static_cast<int>(std::lround((a.geo.y_max_m - b.geo.y_max_m) / px));
  const int x0 = std::max(ax, bx), y0 = std::max(ay, by);
  const int x1 = std::min(ax + a.width, bx + b.width), y1 = std::min(ay + a.height, by + b.height);
  const auto crop = [&](const io::GeoTiffRaster& r, int ox, int oy) {
    io::GeoTiffRaster c = r;
    c.width = std::max(0, x1 - x0);
    c.height = std::max(0, y1 - y0);
    c.uint8_pixels.assign(static_cast<size_t>(c.width) * c.height * 4, 0);
    for (int y = 0; y < c.height; ++y) {
      std::copy_n(&r.uint8_pixels[((static_cast<size_t>(y + y0 - oy)) * r.width + (x0 - ox)) * 4], c.width * 4,
                  &c.uint8_pixels[static_cast<size_t>(y) * c.width * 4]);
    }
    return c;
  };
  return {crop(a, ax, ay), crop(b, bx, by)};
}

size_t CoveredCells(const io::GeoTiffRaster& r) {
  size_t n = 0;
  for (size_t i = 3; i < r.uint8_pixels.size(); i += 4) n += r.uint8_pixels[i] != 0;
  return n;
}

std::vector<uint8_t> FileBytes(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return {};
  std::vector<uint8_t> b;
  uint8_t buf[65536];
  for (size_t n; (n = std::fread(buf, 1, sizeof buf, f)) > 0;) b.insert(b.end(), buf, buf + n);
  std::fclose(f);
  return b;
}

// One simulated two-strip flight for all tests (320x180 frames: the 1080p
// geometry at ~21 cm GSD, so frames are decoded full size at the 0.5 m preview
// GSD).
class PreviewTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    testing::SmallFlightSpec spec;
    spec.seed = 11;
    spec.frames = 40;
    spec.strips = 2;
    dir_ = new std::string(testing::WriteSmallFlight(testing::SmallFlight(spec), "preview_test"));
    flight_ = new Flight(ReadFlight(*dir_ + "/flight"));
  }
  static void TearDownTestSuite() {
    delete flight_;
    delete dir_;
  }
  static StreamConfig Config() {
    StreamConfig c;
    c.preview_gsd_m = 0.5;
    return c;
  }
  static std::string* dir_;
  static Flight* flight_;
};
std::string* PreviewTest::dir_ = nullptr;
Flight* PreviewTest::flight_ = nullptr;

// Previews every 8 frames through one IncrementalPreview, each compared with
// a from-scratch preview of the same frames on the same grid (a fresh
// instance) and the last with BuildPreview (another tile lattice: compared on
// the common extent).
TEST_F(PreviewTest, IncrementalMatchesFromScratchAndRendersOnlyWhatChanged) {
  const StreamConfig c = Config();
  api::IncrementalPreview inc;
  const size_t n = flight_->cam.frames.size();
  ASSERT_EQ(n, 40u);
  std::vector<api::PreviewReport> reports;
  for (size_t k = 8; k <= n; k += 8) {
    const Flight snap = FlightUntilFrame(*flight_, k);
    const std::string tif = *dir_ + "/inc_" + std::to_string(k) + ".tif";
    const api::PreviewReport r = inc.Build(snap, c, tif);
    reports.push_back(r);
    api::IncrementalPreview fresh;
    const std::string ref_tif = *dir_ + "/scratch_" + std::to_string(k) + ".tif";
    const api::PreviewReport ref = fresh.Build(snap, c, ref_tif);
    EXPECT_FALSE(ref.incremental);
    EXPECT_EQ(ref.tiles_reused, 0u);
    EXPECT_EQ(ref.tiles_rendered, ref.tiles_processed);
    EXPECT_EQ(r.tiles_rendered + r.tiles_reused, r.tiles_processed);

    // The grids may differ by a row or column at the far edges (the kept
    // DTM's extent is not exactly the DTM of all scans'): compared on the
    // common extent.
    const auto [a, b] = CommonExtent(io::ReadGeoTiff(tif), io::ReadGeoTiff(ref_tif));
    const ortho::RgbaDifference d = ortho::CompareRgba(a, b);
    std::printf("%zu frames: %zu of %zu tiles rendered (%zu reused; new %zu frames %zu pose %zu terrain %zu), "
                "%dx%d px (scratch %dx%d), %zu frame loads (scratch %zu), %zu scans "
                "gridded; vs scratch: %zu covered, %zu alpha mismatch, mean %.3f DN, max %d DN, %.4f within 2 DN; "
                "%.3f s (scratch %.3f s)\n",
                k, r.tiles_rendered, r.tiles_processed, r.tiles_reused, r.miss_absent, r.miss_frames, r.miss_pose,
                r.miss_terrain, r.width, r.height, ref.width, ref.height, r.frame_loads, ref.frame_loads,
                r.scans_gridded, d.covered, d.alpha_mismatch, d.mean_abs, d.max, d.WithinTwoFraction(), r.wall_s,
                ref.wall_s);
    ASSERT_TRUE(d.comparable);
    EXPECT_GT(d.covered, 20000u);
    EXPECT_LT(d.alpha_mismatch, d.covered / 100);
    EXPECT_LT(d.mean_abs, 1.0);
    EXPECT_GT(d.WithinTwoFraction(), 0.95);
    if (k == 8) {
      EXPECT_FALSE(r.incremental);
      EXPECT_EQ(d.max, 0);  // the first build is the from-scratch one
    } else {
      EXPECT_TRUE(r.incremental);
      // Every tile may be rendered again when the fusion moved the poses of
      // old frames beyond the tolerance (after strip 1's turn, 24 frames);
      // otherwise the tiles no new frame touches are reused.
      if (r.miss_pose == 0) {
        EXPECT_GT(r.tiles_reused, 0u);
        EXPECT_LT(r.tiles_rendered, r.tiles_processed);
        EXPECT_EQ(r.tiles_rendered, r.miss_absent + r.miss_frames + r.miss_terrain);
      }
      if (k == n) {
        EXPECT_LT(r.frame_loads, ref.frame_loads);
      }
    }
  }
  // Later previews render a bounded number of tiles while the grid grows.
  EXPECT_LT(reports.back().tiles_rendered * 2, reports.back().tiles_processed);
  EXPECT_GE(inc.CachedTiles(), reports.back().tiles_processed);

  // BuildPreview (512 px tiles, its own lattice) on the whole flight.
  const std::string old_tif = *dir_ + "/build_preview.tif";
  const api::PreviewReport old = api::BuildPreview(*flight_, c, old_tif);
  EXPECT_FALSE(old.incremental);
  EXPECT_EQ(old.frames_used, reports.back().frames_used);
  const auto [a, b] = CommonExtent(io::ReadGeoTiff(*dir_ + "/inc_40.tif"), io::ReadGeoTiff(old_tif));
  const ortho::RgbaDifference d = ortho::CompareRgba(a, b);
  std::printf("vs BuildPreview: %zu covered (of %zu / %zu), %zu alpha mismatch, mean %.3f DN, max %d DN, "
              "%.4f within 2 DN\n",
              d.covered, CoveredCells(a), CoveredCells(b), d.alpha_mismatch, d.mean_abs, d.max,
              d.WithinTwoFraction());
  ASSERT_TRUE(d.comparable);
  EXPECT_GT(d.covered, CoveredCells(b) * 99 / 100);
  EXPECT_LT(d.mean_abs, 1.0);
  EXPECT_GT(d.WithinTwoFraction(), 0.95);
}

// Previews whose fusion reads a window of samples (resident_imu_seconds
// 30: fused from a kept state >= 15 s before the last sample; the flight
// given only the samples from ImuNeededFrom() on, as the stream does)
// against previews fusing all the samples: the same until the fusion first
// restarts from a kept state (after the turn that settles the attitude:
// windowed_fusion.h), then the same frames placed and a close image (the
// frames before the window keep the priors of the last fusion that had
// them): < 0.5 DN mean difference (measured 0.05) where the priors frozen
// before the turn gave 1-3 DN, and garbage poses would give tens.
TEST_F(PreviewTest, WindowedFusionGivesClosePreviews) {
  StreamConfig windowed = Config(), all = Config();
  windowed.resident_imu_seconds = 30;
  all.resident_imu_seconds = 0;
  api::IncrementalPreview w, a;
  const size_t n = flight_->cam.frames.size();
  size_t last_samples = 0;
  for (size_t k = 8; k <= n; k += 8) {
    Flight snap = FlightUntilFrame(*flight_, k);
    const std::string tif_a = *dir_ + "/all_" + std::to_string(k) + ".tif";
    const api::PreviewReport ra = a.Build(snap, all, tif_a);
    const int64_t from = w.ImuNeededFrom();
    auto& v = snap.imu.samples;
    v.erase(v.begin(), std::lower_bound(v.begin(), v.end(), from,
                                        [](const ImuSample& x, int64_t t) { return x.t_ns < t; }));
    last_samples = v.size();
    const std::string tif_w = *dir_ + "/windowed_" + std::to_string(k) + ".tif";
    const api::PreviewReport rw = w.Build(snap, windowed, tif_w);
    EXPECT_EQ(rw.frames_used, ra.frames_used);
    const auto [x, y] = CommonExtent(io::ReadGeoTiff(tif_w), io::ReadGeoTiff(tif_a));
    const ortho::RgbaDifference d = ortho::CompareRgba(x, y);
    std::printf("%zu frames, %zu IMU samples given from %.1f s: %zu covered, %zu alpha mismatch, mean %.3f DN, "
                "%.4f within 2 DN\n",
                k, v.size(), 1e-9 * static_cast<double>(v.front().t_ns - flight_->imu.samples.front().t_ns),
                d.covered, d.alpha_mismatch, d.mean_abs, d.WithinTwoFraction());
    ASSERT_TRUE(d.comparable);
    EXPECT_GT(d.covered, 20000u);
    if (k <= 24) {
      EXPECT_EQ(d.max, 0);
    } else {
      EXPECT_LT(d.alpha_mismatch, d.covered / 1000);
      EXPECT_LT(d.mean_abs, 0.5);
    }
  }
  // The last preview was given (and fused) about half the flight's samples.
  EXPECT_LT(last_samples * 10, flight_->imu.samples.size() * 6);
}

// The kept radar DTM (windows merged) against the DTM of all scans at once.
TEST_F(PreviewTest, KeptTerrainMatchesTheDtmOfAllScans) {
  const StreamConfig c = Config();
  api::IncrementalPreview inc;
  const size_t n = flight_->cam.frames.size();
  for (size_t k = 5; k <= n; k += 5) inc.Build(FlightUntilFrame(*flight_, k), c, *dir_ + "/dtm_inc.tif");
  const terrain::Terrain kept = inc.KeptTerrain();
  ASSERT_FALSE(kept.empty());

  const LocalFrame frame(flight_->Origin());
  const fusion::FusedTrajectory traj = fusion::FuseFlight(*flight_, frame, fusion::FusionOptions{}, nullptr);
  const terrain::Terrain all = terrain::BuildRadarTerrain(
      *flight_->radar,
      [&](int64_t t) -> std::optional<Rigid3d> {
        if (!traj.Covers(t)) return std::nullopt;
        return traj.WorldFromBody(t);
      },
      terrain::RadarTerrainOptions{});
  size_t both = 0, only_all = 0, only_kept = 0;
  std::vector<double> diff;
  const terrain::GridGeometry& g = all.geometry();
  for (int r = 0; r < g.rows; ++r) {
    for (int col = 0; col < g.cols; ++col) {
      const double a = all.CellHeight(col, r), k = kept.Height(g.CellX(col), g.CellY(r));
      if (std::isfinite(a) && std::isfinite(k)) {
        ++both;
        diff.push_back(std::abs(a - k));
      } else if (std::isfinite(a)) {
        ++only_all;
      } else if (std::isfinite(k)) {
        ++only_kept;
      }
    }
  }
  ASSERT_GT(both, 1000u);
  std::sort(diff.begin(), diff.end());
  const double median = diff[diff.size() / 2], p99 = diff[diff.size() * 99 / 100];
  std::printf("kept vs all-scans DTM: %zu cells in both, %zu only in all, %zu only in kept; |dz| median %.3f m, "
              "p99 %.3f m, max %.3f m\n",
              both, only_all, only_kept, median, p99, diff.back());
  // Measured (previews every 5 frames): 33958 cells in both, 593 only in
  // the DTM of all scans (edge fill), median 0.016 m, p99 0.50 m; since
  // session 8 (stale scans gridded again run by run, not from the first
  // moved one to the end) 33960, 591, median 0.017 m, p99 0.52 m. Without
  // re-gridding the scans whose poses the fusion moved: median 0.03 m, p99
  // 0.74 m; a kept grid one cell off: median ~0.2 m.
  EXPECT_LT(only_all, both / 40);
  EXPECT_LT(median, 0.04);
  EXPECT_LT(p99, 0.7);
}

// Without radar: a plane below the cameras (its height follows their median,
// which moves less than the terrain tolerance here), later previews reuse
// tiles too.
TEST_F(PreviewTest, WithoutRadarOnAPlane) {
  const StreamConfig c = Config();
  api::IncrementalPreview inc;
  for (size_t k : {8, 16, 24}) {
    Flight snap = FlightUntilFrame(*flight_, k);
    snap.radar.reset();
    const api::PreviewReport r = inc.Build(snap, c, *dir_ + "/plane_inc.tif");
    api::IncrementalPreview fresh;
    const api::PreviewReport ref = fresh.Build(snap, c, *dir_ + "/plane_ref.tif");
    EXPECT_THAT(r.terrain, HasSubstr("plane"));
    EXPECT_EQ(r.miss_terrain, 0u);
    if (k > 8 && r.miss_pose == 0) {
      EXPECT_GT(r.tiles_reused, 0u);
    }
    const auto [x, y] =
        CommonExtent(io::ReadGeoTiff(*dir_ + "/plane_inc.tif"), io::ReadGeoTiff(*dir_ + "/plane_ref.tif"));
    const ortho::RgbaDifference d = ortho::CompareRgba(x, y);
    std::printf("no radar, %zu frames: %zu of %zu tiles rendered, vs scratch mean %.3f DN, %.4f within 2 DN\n", k,
                r.tiles_rendered, r.tiles_processed, d.mean_abs, d.WithinTwoFraction());
    ASSERT_TRUE(d.comparable);
    EXPECT_GT(d.covered, 20000u);
    EXPECT_LT(d.mean_abs, 1.0);
    EXPECT_GT(d.WithinTwoFraction(), 0.95);
  }
}

// The same sequence of flights gives the same files.
TEST_F(PreviewTest, Deterministic) {
  const StreamConfig c = Config();
  api::IncrementalPreview p1, p2;
  for (size_t k : {10, 20, 30}) {
    const Flight snap = FlightUntilFrame(*flight_, k);
    const std::string t1 = *dir_ + "/det1.tif", t2 = *dir_ + "/det2.tif";
    p1.Build(snap, c, t1);
    p2.Build(snap, c, t2);
    const std::vector<uint8_t> b1 = FileBytes(t1), b2 = FileBytes(t2);
    ASSERT_GT(b1.size(), 1000u);
    EXPECT_TRUE(b1 == b2) << k << " frames";
  }
}

// ExtendFlight appends what a snapshot lacks: the same samples as a copy.
TEST_F(PreviewTest, ExtendFlightEqualsACopy) {
  Flight snap;
  for (size_t k : {1, 7, 8, 25, 40}) {
    const Flight grown = FlightUntilFrame(*flight_, k);
    api::ExtendFlight(grown, &snap);
    ASSERT_EQ(snap.cam.frames.size(), k);
    EXPECT_EQ(snap.cam.frames.back().filename, grown.cam.frames.back().filename);
    ASSERT_EQ(snap.imu.samples.size(), grown.imu.samples.size());
    EXPECT_EQ(snap.imu.samples.back().t_ns, grown.imu.samples.back().t_ns);
    ASSERT_EQ(snap.gnss.samples.size(), grown.gnss.samples.size());
    ASSERT_TRUE(snap.radar.has_value());
    ASSERT_EQ(snap.radar->scans.size(), grown.radar->scans.size());
    ASSERT_EQ(snap.radar->points.size(), grown.radar->points.size());
    EXPECT_EQ(snap.radar->points.back().x, grown.radar->points.back().x);
    EXPECT_EQ(snap.radar->scans.back().end, grown.radar->scans.back().end);
    EXPECT_EQ(snap.cam.model.width, grown.cam.model.width);
    EXPECT_EQ(snap.Origin().lat_deg, grown.Origin().lat_deg);
  }
  // Not an extension (fewer frames): copied whole.
  const Flight shorter = FlightUntilFrame(*flight_, 10);
  api::ExtendFlight(shorter, &snap);
  EXPECT_EQ(snap.cam.frames.size(), 10u);
  EXPECT_EQ(snap.radar->points.size(), shorter.radar->points.size());
}

// Errors: not enough data yet throws (and the kept state stays usable);
// cancellation throws PreviewCancelled and writes nothing; an unreadable frame
// names its file.
TEST_F(PreviewTest, Errors) {
  const StreamConfig c = Config();
  api::IncrementalPreview inc;
  Flight empty = FlightUntilFrame(*flight_, 4);
  empty.imu.samples.resize(1);
  try {
    inc.Build(empty, c, *dir_ + "/err.tif");
    ADD_FAILURE() << "no exception";
  } catch (const std::exception& e) {
    EXPECT_THAT(e.what(), HasSubstr("fewer than 2 IMU samples"));
  }
  EXPECT_FALSE(std::filesystem::exists(*dir_ + "/err.tif"));
  const api::PreviewReport r1 = inc.Build(FlightUntilFrame(*flight_, 12), c, *dir_ + "/err.tif");
  EXPECT_EQ(r1.frames_used, 12);

  const std::atomic<bool> cancel{true};
  EXPECT_THROW(inc.Build(FlightUntilFrame(*flight_, 20), c, *dir_ + "/cancelled.tif", &cancel),
               api::PreviewCancelled);
  EXPECT_FALSE(std::filesystem::exists(*dir_ + "/cancelled.tif"));

  Flight broken = FlightUntilFrame(*flight_, 24);
  broken.cam.frames[22].filename = "missing.jpg";
  try {
    inc.Build(broken, c, *dir_ + "/broken.tif");
    ADD_FAILURE() << "no exception";
  } catch (const std::exception& e) {
    EXPECT_THAT(e.what(), HasSubstr("missing.jpg"));
    EXPECT_THAT(e.what(), HasSubstr("unreadable frame"));
  }
  // After the errors the next preview works and matches a from-scratch one.
  const Flight snap = FlightUntilFrame(*flight_, 28);
  const api::PreviewReport r2 = inc.Build(snap, c, *dir_ + "/after.tif");
  EXPECT_TRUE(r2.incremental);
  api::IncrementalPreview fresh;
  fresh.Build(snap, c, *dir_ + "/after_ref.tif");
  const auto [a, b] = CommonExtent(io::ReadGeoTiff(*dir_ + "/after.tif"), io::ReadGeoTiff(*dir_ + "/after_ref.tif"));
  const ortho::RgbaDifference d = ortho::CompareRgba(a, b);
  ASSERT_TRUE(d.comparable);
  EXPECT_LT(d.mean_abs, 1.0);
}

// The stream's preview worker (ExtendFlight + IncrementalPreview under the
// real threads): two streams of the same pushes, each waiting for the
// preview every 8 frames, write the same preview bytes each time, and the
// later previews reuse tiles (their progress messages say so).
TEST_F(PreviewTest, StreamPreviewsAreDeterministicAndIncremental) {
  const auto stream = [&](const std::string& tag, std::vector<std::string>* messages) {
    std::vector<std::vector<uint8_t>> files;
    std::mutex mu;
    Options o;
    o.progress = [&](const Progress& pr) {
      if (pr.stage != "preview" || pr.preview_path.empty()) return;
      std::lock_guard<std::mutex> lock(mu);
      messages->push_back(pr.message);
    };
    Pipeline p(o);
    StreamConfig c = StreamConfigFromFlight(*dir_ + "/flight");
    c.output_dir = *dir_ + "/stream_" + tag;
    c.preview_every_frames = 8;
    c.provisional_every_frames = 0;
    c.extract_while_streaming = false;
    p.Start(c);
    api::ReplayOptions replay;
    replay.after_frame = [&](size_t f) {
      if ((f + 1) % 8 != 0) return;
      const int want = static_cast<int>((f + 1) / 8);
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
      while (p.Status().previews < want && p.Status().last_preview_error.empty() &&
             std::chrono::steady_clock::now() < deadline) {
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
      ASSERT_EQ(p.Status().previews, want) << p.Status().last_preview_error;
      files.push_back(FileBytes(c.output_dir + "/preview.tif"));
    };
    api::ReplayFlight(*flight_, p, replay);
    return files;
  };
  std::vector<std::string> m1, m2;
  const std::vector<std::vector<uint8_t>> a = stream("a", &m1), b = stream("b", &m2);
  ASSERT_EQ(a.size(), 5u);
  ASSERT_EQ(b.size(), 5u);
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_GT(a[i].size(), 1000u);
    EXPECT_TRUE(a[i] == b[i]) << "preview " << i;
  }
  ASSERT_EQ(m1.size(), 5u);
  EXPECT_THAT(m1[0], HasSubstr(" 0 reused"));
  EXPECT_THAT(m1[4], ::testing::Not(HasSubstr(" 0 reused")));
  EXPECT_THAT(m1[4], HasSubstr("kept grid"));
  std::printf("last stream preview: %s\n", m1[4].c_str());
}

// In a stream, a preview that cannot be built is reported in
// StreamStatus::last_preview_error (frames but no IMU yet), and the next
// one clears it once the samples arrive.
TEST_F(PreviewTest, StreamReportsPreviewErrors) {
  StreamConfig c = StreamConfigFromFlight(*dir_ + "/flight");
  c.output_dir = *dir_ + "/stream_err";
  c.preview_every_frames = 2;
  c.provisional_every_frames = 0;
  c.extract_while_streaming = false;
  Pipeline p;
  p.Start(c);
  const auto wait_for = [&](auto done) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (!done(p.Status()) && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
  };
  for (size_t i = 0; i < 2; ++i)
    p.PushFrame(flight_->cam.frames[i].t_ns - c.camera.time_offset_ns, flight_->cam.FramePath(i));
  wait_for([](const StreamStatus& s) { return !s.last_preview_error.empty(); });
  EXPECT_THAT(p.Status().last_preview_error, HasSubstr("fewer than 2 IMU samples"));
  EXPECT_EQ(p.Status().previews, 0);
}  // the destructor stops the stream

}  // namespace
}  // namespace orthofuse
