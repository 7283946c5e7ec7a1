// RenderFrame: geometry against the camera model and the truth poses, and
// radiometry (exposure, vignetting).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "orthofuse/sim/simulator.h"
#include "testing/synthetic_flight.h"

namespace orthofuse {
namespace sim {
namespace {

using orthofuse::testing::SmallFlight;
using orthofuse::testing::SmallFlightSpec;

double SrgbToLinear(double v8) {
  const double s = v8 / 255.0;
  return s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4);
}

double Ncc(const std::vector<double>& a, const std::vector<double>& b) {
  double ma = 0, mb = 0;
  for (size_t i = 0; i < a.size(); ++i) ma += a[i], mb += b[i];
  ma /= a.size();
  mb /= b.size();
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return saa > 0 && sbb > 0 ? sab / std::sqrt(saa * sbb) : 0.0;
}

double StdDev(const std::vector<double>& a) {
  double m = 0, m2 = 0;
  for (double v : a) m += v, m2 += v * v;
  m /= a.size();
  return std::sqrt(std::max(0.0, m2 / a.size() - m * m));
}

// Patch of (2r+1)^2 gray values around a sub-pixel position (bilinear).
std::vector<double> Patch(const cv::Mat& gray, const Eigen::Vector2d& c, int r) {
  cv::Mat patch;
  cv::getRectSubPix(gray, cv::Size(2 * r + 1, 2 * r + 1), cv::Point2f(c.x(), c.y()), patch, CV_32F);
  std::vector<double> v;
  for (int y = 0; y < patch.rows; ++y) {
    for (int x = 0; x < patch.cols; ++x) v.push_back(patch.at<float>(y, x));
  }
  return v;
}

cv::Mat ToGray(const cv::Mat& bgr) {
  cv::Mat gray;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  return gray;
}

SimulatedFlight Flight640(SceneKind scene, uint64_t seed, int frames) {
  SmallFlightSpec spec;
  spec.scene = scene;
  spec.seed = seed;
  spec.frames = frames;
  spec.width = 640;
  spec.height = 360;
  spec.radar = false;
  return SmallFlight(spec);
}

TEST(RenderTest, SizeTypeAndDeterminism) {
  const SimulatedFlight s = SmallFlight(SceneKind::kRoad, 1, 3, 96, 54);
  const cv::Mat a = RenderFrame(s, 1), b = RenderFrame(s, 1), c = RenderFrame(s, 2);
  ASSERT_EQ(a.type(), CV_8UC3);
  ASSERT_EQ(a.cols, 96);
  ASSERT_EQ(a.rows, 54);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(a, c, cv::NORM_L1), 0.0);
  EXPECT_THROW(RenderFrame(s, 3), std::out_of_range);
}

// A ground point seen by two overlapping frames, projected with the truth
// poses and the camera model, gives matching image patches; a point 1.5 m
// off does not.
TEST(RenderTest, GroundPointProjectsToMatchingPatchesInOverlappingFrames) {
  const SimulatedFlight s = Flight640(SceneKind::kRoad, 2, 4);
  const CameraModel& cam = s.flight.cam.model;
  const cv::Mat g0 = ToGray(RenderFrame(s, 1)), g1 = ToGray(RenderFrame(s, 2));
  const Rigid3d &w_c0 = s.truth.world_from_cam[1], &w_c1 = s.truth.world_from_cam[2];
  std::vector<double> ncc_truth, ncc_off;
  const int r = 7;
  for (int v = 30; v < cam.height - 30; v += 25) {
    for (int u = 30; u < cam.width - 30; u += 25) {
      const Eigen::Vector3d ray = w_c0.rotation * cam.Unproject(Eigen::Vector2d(u, v));
      double t;
      ASSERT_TRUE(s.scene->IntersectGround(w_c0.translation, ray, 1e3, &t));
      const Eigen::Vector3d X = w_c0.translation + t * ray;
      Eigen::Vector2d p1, p1_off;
      if (!cam.Project(w_c1.Inverse() * X, &p1) || !cam.InImage(p1, r + 2)) continue;
      const Eigen::Vector3d X_off(X.x() + 1.5, X.y(), s.scene->GroundHeight(X.x() + 1.5, X.y()));
      if (!cam.Project(w_c1.Inverse() * X_off, &p1_off) || !cam.InImage(p1_off, r + 2)) continue;
      const std::vector<double> a = Patch(g0, Eigen::Vector2d(u, v), r);
      if (StdDev(a) < 2.0) continue;  // needs texture
      ncc_truth.push_back(Ncc(a, Patch(g1, p1, r)));
      ncc_off.push_back(Ncc(a, Patch(g1, p1_off, r)));
    }
  }
  ASSERT_GT(ncc_truth.size(), 100u);
  std::sort(ncc_truth.begin(), ncc_truth.end());
  std::sort(ncc_off.begin(), ncc_off.end());
  EXPECT_GT(ncc_truth[ncc_truth.size() / 2], 0.9);
  EXPECT_GT(ncc_truth[ncc_truth.size() / 10], 0.75);
  EXPECT_LT(ncc_off[ncc_off.size() / 2], 0.6);
}

// Every pixel shows the albedo at the ground point its (distorted) ray
// meets: patches predicted from Scene::Albedo match the image, also in the
// corners where distortion moves points by several pixels.
TEST(RenderTest, PixelsShowTheAlbedoAtTheirGroundPoint) {
  const SimulatedFlight s = Flight640(SceneKind::kHill, 4, 3);
  const CameraModel& cam = s.flight.cam.model;
  CameraModel pinhole = cam;  // the same camera without distortion: a control
  pinhole.k1 = pinhole.k2 = pinhole.p1 = pinhole.p2 = 0;
  const cv::Mat gray = ToGray(RenderFrame(s, 1));
  const Rigid3d& w_c = s.truth.world_from_cam[1];
  auto predicted_patch = [&](const CameraModel& model, int cu, int cv, int r) {
    std::vector<double> v;
    for (int y = cv - r; y <= cv + r; ++y) {
      for (int x = cu - r; x <= cu + r; ++x) {
        const Eigen::Vector3d ray = w_c.rotation * model.Unproject(Eigen::Vector2d(x, y));
        double t;
        EXPECT_TRUE(s.scene->IntersectGround(w_c.translation, ray, 1e3, &t));
        const Eigen::Vector3d X = w_c.translation + t * ray;
        const double footprint = t * ray.norm() / cam.fx;
        const Eigen::Vector3f a = s.scene->Albedo(X.x(), X.y(), footprint);
        v.push_back(std::pow(0.3 * a.x() + 0.59 * a.y() + 0.11 * a.z(), 1.0 / 2.2));
      }
    }
    return v;
  };
  const int r = 10;
  int n = 0;
  for (const auto& c : std::vector<std::pair<int, int>>{{20, 20}, {619, 20}, {20, 339}, {619, 339}, {320, 180},
                                                        {150, 300}, {500, 60}}) {
    const std::vector<double> image = Patch(gray, Eigen::Vector2d(c.first, c.second), r);
    if (StdDev(image) < 2.0) continue;
    ++n;
    const double ncc = Ncc(image, predicted_patch(cam, c.first, c.second, r));
    EXPECT_GT(ncc, 0.85) << "patch at " << c.first << "," << c.second;
    if (c.first < 100 || c.first > 540) {  // corners: the control must fail
      EXPECT_LT(Ncc(image, predicted_patch(pinhole, c.first, c.second, r)), ncc - 0.15)
          << "corner patch at " << c.first << "," << c.second << " does not depend on the distortion";
    }
  }
  EXPECT_GE(n, 4);
}

// Linear intensity / albedo: per-frame gain ratios and a darker periphery.
TEST(RenderTest, ExposureGainAndVignetting) {
  const SimulatedFlight s = Flight640(SceneKind::kFlat, 5, 6);
  const CameraModel& cam = s.flight.cam.model;
  auto mean_ratio = [&](size_t frame, const cv::Mat& img, bool centre) {
    const Rigid3d& w_c = s.truth.world_from_cam[frame];
    double sum = 0;
    int n = 0;
    for (int y = 4; y < cam.height; y += 9) {
      for (int x = 4; x < cam.width; x += 9) {
        const double rx = (x - cam.cx) / cam.cx, ry = (y - cam.cy) / cam.cy;
        const double rr = std::sqrt(rx * rx + ry * ry);
        if (centre ? rr > 0.25 : rr < 0.95) continue;
        const Eigen::Vector3d ray = w_c.rotation * cam.Unproject(Eigen::Vector2d(x, y));
        double t;
        if (!s.scene->IntersectGround(w_c.translation, ray, 1e3, &t)) continue;
        const Eigen::Vector3d X = w_c.translation + t * ray;
        const Eigen::Vector3f a = s.scene->Albedo(X.x(), X.y(), t * ray.norm() / cam.fx);
        const cv::Vec3b p = img.at<cv::Vec3b>(y, x);
        sum += SrgbToLinear(p[1]) / a.y();
        ++n;
      }
    }
    return sum / n;
  };
  std::vector<double> centre, corner;
  for (size_t i = 0; i < 6; ++i) {
    const cv::Mat img = RenderFrame(s, i);
    centre.push_back(mean_ratio(i, img, true));
    corner.push_back(mean_ratio(i, img, false));
  }
  for (size_t i = 0; i < 6; ++i) {
    EXPECT_LT(corner[i] / centre[i], 0.85) << "vignetting, frame " << i;
    EXPECT_GT(corner[i] / centre[i], 0.5) << "frame " << i;
    // Relative brightness follows the exposure gain (within 3 %).
    EXPECT_NEAR((centre[i] / centre[0]) / (s.truth.frame_exposure_gain[i] / s.truth.frame_exposure_gain[0]), 1.0,
                0.03)
        << "frame " << i;
  }
}

}  // namespace
}  // namespace sim
}  // namespace orthofuse
