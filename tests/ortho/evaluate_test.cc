#include "orthofuse/ortho/evaluate.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "ortho/ortho_fixture.h"
#include "orthofuse/terrain/dtm_geotiff.h"
#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using testing::GetSmallFlight;
using testing::SmallFlight;

// One ortho of the small flight for the evaluation tests.
const ortho::OrthoImage& SmallOrtho() {
  static const ortho::OrthoImage img = [] {
    const SmallFlight& f = GetSmallFlight();
    return ortho::ComputeOrthophoto(f.Source(), f.sim.flight.cam.model, f.sim.truth.world_from_cam,
                                    f.truth_terrain, f.frame, {});
  }();
  return img;
}

// Moving the georeferencing by a known sub-pixel (and a multi-pixel) amount
// moves the measured error by exactly that.
TEST(Evaluate, GeolocationMeasuresAKnownShift) {
  const SmallFlight& f = GetSmallFlight();
  const ortho::MapProjection proj(f.frame, 0);
  const ortho::GeolocationResult base = ortho::EvaluateGeolocation(SmallOrtho(), proj, *f.sim.scene, {});
  for (const auto& [de, dn] : {std::pair<double, double>{0.4, -0.7}, {-3.3, 2.2}}) {
    ortho::OrthoImage shifted = SmallOrtho();
    const double gsd = shifted.geo.pixel_size_m;
    shifted.geo.x_min_m += de * gsd;  // the content now sits de px east of the truth
    shifted.geo.y_max_m += dn * gsd;  // and dn px north
    const ortho::GeolocationResult g = ortho::EvaluateGeolocation(shifted, proj, *f.sim.scene, {});
    EXPECT_GE(g.patches_used, 30u);
    EXPECT_NEAR(g.mean_east_m / gsd - base.mean_east_m / gsd, de, 0.05);
    EXPECT_NEAR(g.mean_north_m / gsd - base.mean_north_m / gsd, dn, 0.05);
    EXPECT_NEAR(g.rms_px, std::hypot(de, dn), 0.1);
    EXPECT_NEAR(g.rms_m, g.rms_px * gsd, 1e-9);
  }
}

// Low texture and shifts beyond the search window are skipped, not guessed.
TEST(Evaluate, GeolocationSkipsPatchesItCannotMeasure) {
  const SmallFlight& f = GetSmallFlight();
  const ortho::MapProjection proj(f.frame, 0);
  ortho::OrthoImage flat = SmallOrtho();
  for (size_t i = 0; i < flat.rgba.size(); i += 4) flat.rgba[i] = flat.rgba[i + 1] = flat.rgba[i + 2] = 90;
  const ortho::GeolocationResult g = ortho::EvaluateGeolocation(flat, proj, *f.sim.scene, {});
  EXPECT_GT(g.patches_tried, 30u);
  EXPECT_EQ(g.patches_used, 0u);
  EXPECT_TRUE(std::isnan(g.rms_px));
  ortho::OrthoImage far = SmallOrtho();
  far.geo.x_min_m += 12 * far.geo.pixel_size_m;  // beyond the 8 px search radius
  const ortho::GeolocationResult h = ortho::EvaluateGeolocation(far, proj, *f.sim.scene, {});
  EXPECT_LT(h.patches_used, g.patches_tried / 10 + 1);
  ortho::GeolocationOptions bad;
  bad.search_px = 0;
  EXPECT_THROW(ortho::EvaluateGeolocation(SmallOrtho(), proj, *f.sim.scene, bad), OptionsError);
}

// Coverage counts add up: blanking the north half and then the south half
// of the ortho leaves covered samples that sum to the full count; blanking
// everything leaves none of the (unchanged) footprint covered.
TEST(Evaluate, CoverageCountsAddUp) {
  const SmallFlight& f = GetSmallFlight();
  const ortho::MapProjection proj(f.frame, 0);
  const CameraModel& cam = f.sim.flight.cam.model;
  const ortho::OrthoImage& full = SmallOrtho();
  const int step = 2, split = (full.height / 2) / step * step;  // on the sample grid
  auto blank_rows = [&](int r0, int r1) {
    ortho::OrthoImage o = full;
    for (int r = r0; r < r1; ++r) {
      for (int c = 0; c < o.width; ++c) o.rgba[(static_cast<size_t>(r) * o.width + c) * 4 + 3] = 0;
    }
    return ortho::EvaluateCoverage(o, proj, *f.sim.scene, cam, f.sim.truth.world_from_cam, step);
  };
  const ortho::CoverageResult all =
      ortho::EvaluateCoverage(full, proj, *f.sim.scene, cam, f.sim.truth.world_from_cam, step);
  const ortho::CoverageResult north = blank_rows(0, split), south = blank_rows(split, full.height);
  const ortho::CoverageResult none = blank_rows(0, full.height);
  EXPECT_EQ(north.footprint_samples, all.footprint_samples);
  EXPECT_EQ(north.covered_samples + south.covered_samples, all.covered_samples);
  EXPECT_GT(north.covered_samples, all.covered_samples / 4);
  EXPECT_GT(south.covered_samples, all.covered_samples / 4);
  EXPECT_EQ(none.covered_samples, 0u);
  EXPECT_EQ(none.fraction, 0.0);
  // The footprint area: 16 frames of ~67 x 38 m overlapping; between one
  // frame's and the sum of all.
  EXPECT_GT(all.footprint_area_m2, 67.0 * 37.0);
  EXPECT_LT(all.footprint_area_m2, 16 * 67.0 * 39.0);
}

TEST(Evaluate, DtmErrorOfAKnownOffset) {
  const SmallFlight& f = GetSmallFlight();
  std::vector<float> raised = f.truth_terrain.heights();
  for (float& h : raised) h += 0.25f;
  const std::string path = testing::MakeTempDir("eval") + "/dtm.tif";
  terrain::WriteDtmGeoTiff(path, terrain::Terrain(f.truth_terrain.geometry(), raised), f.frame);
  const io::GeoTiffRaster dtm = io::ReadGeoTiff(path);
  const ortho::MapProjection proj(f.frame, dtm.geo.epsg);
  const ortho::DtmErrorResult d = ortho::EvaluateDtm(dtm, proj, *f.sim.scene);
  EXPECT_GT(d.cells, 10000u);
  // The 1 m truth grid is bilinear between exact samples of the smooth ground: ~1 cm.
  EXPECT_NEAR(d.mean_m, 0.25, 0.01);
  EXPECT_NEAR(d.rms_m, 0.25, 0.02);
  EXPECT_LT(d.max_abs_m, 0.4);
}

TEST(Evaluate, AteOfKnownPerturbations) {
  const SmallFlight& f = GetSmallFlight();
  ortho::TumTrajectory est;
  const Eigen::Vector3d offset(0.1, -0.2, 0.05);
  const Eigen::Quaterniond yaw(Eigen::AngleAxisd(0.5 * M_PI / 180, Eigen::Vector3d::UnitZ()));
  for (size_t i = 0; i < f.sim.truth.world_from_cam.size(); ++i) {
    Rigid3d p = f.sim.truth.world_from_cam[i];
    p.translation += offset;
    p.rotation = yaw * p.rotation;
    est.poses.push_back({f.sim.truth.frame_t_ns[i], p});
  }
  const ortho::AteResult a = ortho::EvaluateTrajectory(est, f.sim.truth, f.frame);
  EXPECT_EQ(a.matched, f.sim.truth.world_from_cam.size());
  EXPECT_NEAR(a.rms_m, offset.norm(), 1e-9);
  EXPECT_NEAR(a.rms_horizontal_m, offset.head<2>().norm(), 1e-9);
  EXPECT_NEAR(a.rms_vertical_m, 0.05, 1e-9);
  EXPECT_NEAR(a.rms_rotation_deg, 0.5, 1e-6);

  // The same truth poses expressed in a world frame 300 m away: no error once
  // moved back into the truth frame.
  const GeodeticPoint other_origin = f.frame.ToGeodetic({300.0, -200.0, 10.0});
  const LocalFrame other(other_origin);
  ortho::TumTrajectory moved;
  moved.origin = other_origin;
  for (size_t i = 0; i < f.sim.truth.world_from_cam.size(); ++i) {
    const Rigid3d& p = f.sim.truth.world_from_cam[i];
    // Rotation of the other ENU frame against ours from its axes.
    const Eigen::Vector3d o = other.ToEnu(f.frame.ToGeodetic(Eigen::Vector3d::Zero()));
    Eigen::Matrix3d r;
    for (int k = 0; k < 3; ++k) r.col(k) = other.ToEnu(f.frame.ToGeodetic(Eigen::Vector3d::Unit(k))) - o;
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Eigen::Matrix3d r_oe = svd.matrixU() * svd.matrixV().transpose();
    moved.poses.push_back(
        {f.sim.truth.frame_t_ns[i],
         Rigid3d(Eigen::Quaterniond(r_oe) * p.rotation, other.ToEnu(f.frame.ToGeodetic(p.translation)))});
  }
  const ortho::AteResult b = ortho::EvaluateTrajectory(moved, f.sim.truth, f.frame);
  EXPECT_EQ(b.matched, f.sim.truth.world_from_cam.size());
  EXPECT_LT(b.rms_m, 1e-6);
  EXPECT_LT(b.rms_rotation_deg, 1e-4);
}

TEST(Evaluate, OrthoFromGeoTiffChecksTheRaster) {
  io::GeoTiffRaster rgb;
  rgb.width = 2;
  rgb.height = 1;
  rgb.bands = 3;
  rgb.type = io::SampleType::kUint8;
  rgb.uint8_pixels = {1, 2, 3, 4, 5, 6};
  const ortho::OrthoImage o = ortho::OrthoFromGeoTiff(rgb, "x.tif");
  EXPECT_EQ(o.rgba, (ortho::PixelBuffer{1, 2, 3, 255, 4, 5, 6, 255}));
  io::GeoTiffRaster f32;
  f32.width = f32.height = 1;
  f32.type = io::SampleType::kFloat32;
  f32.float_pixels = {1.0f};
  EXPECT_THROW(ortho::OrthoFromGeoTiff(f32, "dtm.tif"), InputError);
}

TEST(Evaluate, SeamsNeedTheSourceMap) {
  EXPECT_THROW(ortho::EvaluateSeams(SmallOrtho(), {}, {}), OptionsError);
}

// CompareRgba on a 3 x 1 raster pair with known differences: a covered cell
// off by (1, 5, 0), an identical covered cell, and a cell covered in one only.
TEST(Evaluate, CompareRgbaCountsKnownDifferences) {
  io::GeoTiffRaster a, b;
  for (io::GeoTiffRaster* r : {&a, &b}) {
    r->width = 3;
    r->height = 1;
    r->bands = 4;
    r->type = io::SampleType::kUint8;
  }
  a.uint8_pixels = {10, 20, 30, 255, 7, 7, 7, 255, 0, 0, 0, 0};
  b.uint8_pixels = {11, 25, 30, 255, 7, 7, 7, 255, 9, 9, 9, 255};
  const ortho::RgbaDifference d = ortho::CompareRgba(a, b);
  ASSERT_TRUE(d.comparable);
  EXPECT_EQ(d.covered, 2u);
  EXPECT_EQ(d.alpha_mismatch, 1u);
  EXPECT_EQ(d.within2, 1u);  // the identical cell; the other is 5 off in G
  EXPECT_EQ(d.max, 5);
  EXPECT_DOUBLE_EQ(d.mean_max, 2.5);        // (5 + 0) / 2
  EXPECT_DOUBLE_EQ(d.mean_abs, 6.0 / 6.0);  // (1 + 5 + 0 + 0 + 0 + 0) / 6 bands
  EXPECT_DOUBLE_EQ(d.WithinTwoFraction(), 0.5);
  b.width = 2;  // another grid: nothing compared
  EXPECT_FALSE(ortho::CompareRgba(a, b).comparable);
}

}  // namespace
}  // namespace orthofuse
