#include "orthofuse/ortho/illumination.h"

#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "ortho/ortho_fixture.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace {

using testing::GetSmallFlight;
using testing::SmallFlight;

// The solve's input as ComputeOrthophoto makes it: 1/8-size frames.
std::vector<ortho::IlluminationFrame> ReducedFrames(const SmallFlight& f, std::vector<cv::Mat>* keep) {
  std::vector<ortho::IlluminationFrame> out(f.num_frames());
  keep->resize(f.num_frames());
  for (size_t i = 0; i < f.num_frames(); ++i) {
    cv::resize(f.Frames()[i], (*keep)[i], cv::Size(60, 34), 0, 0, cv::INTER_AREA);
    out[i].usable = true;
    out[i].world_from_cam = f.sim.truth.world_from_cam[i];
    out[i].reduced = ortho::FrameImageFromMat((*keep)[i]);
    const Eigen::Vector3d c = out[i].world_from_cam.translation;
    out[i].x_min_m = c.x() - 60;  // generous boxes: the projection decides
    out[i].x_max_m = c.x() + 60;
    out[i].y_min_m = c.y() - 60;
    out[i].y_max_m = c.y() + 60;
  }
  return out;
}

terrain::Bounds2d Area(const SmallFlight& f) {
  terrain::Bounds2d b{1e9, 1e9, -1e9, -1e9};
  for (const Rigid3d& p : f.sim.truth.world_from_cam) {
    b = {std::min(b.x_min_m, p.translation.x() - 40), std::min(b.y_min_m, p.translation.y() - 40),
         std::max(b.x_max_m, p.translation.x() + 40), std::max(b.y_max_m, p.translation.y() + 40)};
  }
  return b;
}

// Largest relative error of the gains after removing the common scale
// (the solve's gauge is the mean log gain; the simulator's is nominal = 1).
double GainError(const std::vector<double>& est, const std::vector<double>& truth) {
  double mean = 0;
  for (size_t i = 0; i < est.size(); ++i) mean += std::log(est[i] / truth[i]);
  mean /= est.size();
  double worst = 0;
  for (size_t i = 0; i < est.size(); ++i)
    worst = std::max(worst, std::abs(std::log(est[i] / truth[i]) - mean));
  return worst;
}

// The simulator's exposure (AR(1), ~8 %) and vignetting (0.4 + 0.6 cos^4).
TEST(Illumination, RecoversExposureGainsAndVignetting) {
  const SmallFlight& f = GetSmallFlight();
  std::vector<cv::Mat> keep;
  const ortho::IlluminationModel m =
      ortho::SolveIllumination(ReducedFrames(f, &keep), f.sim.flight.cam.model, f.truth_terrain, Area(f), {});
  ASSERT_EQ(m.gain.size(), f.num_frames());
  EXPECT_GT(m.samples, 1000u);
  EXPECT_LT(m.rms_log_after, 0.3 * m.rms_log_before);
  // The exposures differ by up to ~30 % across the flight: recovered to 1 %.
  double spread = 0;
  for (double g : f.sim.truth.frame_exposure_gain) spread = std::max(spread, std::abs(std::log(g)));
  EXPECT_GT(spread, 0.05);
  EXPECT_LT(GainError(m.gain, f.sim.truth.frame_exposure_gain), 0.01);
  ASSERT_EQ(m.vignetting.size(), 3u);
  // r^2 up to the image corner (0.59 at 480x270).
  for (double r2 = 0; r2 <= 0.55; r2 += 0.05) {
    const double truth = 0.4 + 0.6 / ((1 + r2) * (1 + r2));
    EXPECT_NEAR(m.Vignetting(r2) / truth, 1.0, 0.015) << "r^2 " << r2;
  }
  for (size_t i = 0; i < m.gain.size(); ++i) {
    EXPECT_NEAR(m.Correction(i, 0.3), 1.0 / (m.gain[i] * m.Vignetting(0.3)), 1e-12);
  }
}

// A bright blob in one frame (a car roof, a specular spot) is down-weighted
// by the Huber loss: that frame's gain stays right.
TEST(Illumination, RobustToALocalOutlier) {
  const SmallFlight& f = GetSmallFlight();
  std::vector<cv::Mat> keep;
  std::vector<ortho::IlluminationFrame> frames = ReducedFrames(f, &keep);
  cv::Mat blob = keep[5].clone();
  cv::circle(blob, cv::Point(30, 17), 6, cv::Scalar(240, 240, 240), cv::FILLED);
  keep[5] = blob;
  frames[5].reduced = ortho::FrameImageFromMat(keep[5]);
  const ortho::IlluminationModel m =
      ortho::SolveIllumination(frames, f.sim.flight.cam.model, f.truth_terrain, Area(f), {});
  EXPECT_LT(GainError(m.gain, f.sim.truth.frame_exposure_gain), 0.015);
}

TEST(Illumination, IdentityWhenDisabledOrWithoutOverlap) {
  const SmallFlight& f = GetSmallFlight();
  std::vector<cv::Mat> keep;
  std::vector<ortho::IlluminationFrame> frames = ReducedFrames(f, &keep);
  ortho::IlluminationOptions off;
  off.enabled = false;
  const ortho::IlluminationModel a =
      ortho::SolveIllumination(frames, f.sim.flight.cam.model, f.truth_terrain, Area(f), off);
  EXPECT_EQ(a.samples, 0u);
  for (double g : a.gain) EXPECT_EQ(g, 1.0);
  EXPECT_EQ(a.Vignetting(0.4), 1.0);
  // One usable frame: nothing is seen twice.
  for (size_t i = 1; i < frames.size(); ++i) frames[i].usable = false;
  const ortho::IlluminationModel b =
      ortho::SolveIllumination(frames, f.sim.flight.cam.model, f.truth_terrain, Area(f), {});
  EXPECT_EQ(b.samples, 0u);
  EXPECT_EQ(b.gain[0], 1.0);
}

TEST(Illumination, RejectsBadOptions) {
  const SmallFlight& f = GetSmallFlight();
  for (auto mutate : std::vector<std::function<void(ortho::IlluminationOptions*)>>{
           [](ortho::IlluminationOptions* o) { o->vignetting_terms = 9; },
           [](ortho::IlluminationOptions* o) { o->observation_sigma = 0; },
           [](ortho::IlluminationOptions* o) {
             o->min_level = 200;
             o->max_level = 100;
           },
           [](ortho::IlluminationOptions* o) { o->max_samples = 1; },
       }) {
    ortho::IlluminationOptions o;
    mutate(&o);
    EXPECT_FALSE(o.Validate().empty());
    EXPECT_THROW(ortho::SolveIllumination({}, f.sim.flight.cam.model, f.truth_terrain, Area(f), o),
                 OptionsError);
  }
}

TEST(Illumination, SrgbCurveRoundTrips) {
  const float* lin = ortho::SrgbToLinearTable();
  EXPECT_EQ(lin[0], 0.0f);
  EXPECT_FLOAT_EQ(lin[255], 1.0f);
  EXPECT_NEAR(lin[128], 0.2158605, 1e-6);  // IEC 61966-2-1
  for (int i = 0; i < 256; ++i) EXPECT_EQ(ortho::LinearToSrgb8(lin[i]), i);
  EXPECT_EQ(ortho::LinearToSrgb8(-1.0f), 0);
  EXPECT_EQ(ortho::LinearToSrgb8(2.0f), 255);
  EXPECT_EQ(ortho::LinearToSrgb8(std::nanf("")), 0);
}

}  // namespace
}  // namespace orthofuse
