#include "orthofuse/feature/extractor.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace feature {
namespace {

// Smoothed random texture: corners and blobs at every scale.
cv::Mat Texture(int w, int h, uint64_t seed) {
  cv::Mat noise(h / 4, w / 4, CV_8U);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::Mat big;
  cv::resize(noise, big, {w, h}, 0, 0, cv::INTER_CUBIC);
  cv::GaussianBlur(big, big, {0, 0}, 1.0);
  return big;
}

// Bright Gaussian blobs (sigma 4 px) on a dark background at known centres.
cv::Mat Blobs(int w, int h, std::vector<cv::Point2d>* centres) {
  cv::Mat f(h, w, CV_32F, cv::Scalar(20));
  for (double y = 40.3; y < h - 40; y += 60) {
    for (double x = 40.7; x < w - 40; x += 60) centres->push_back({x, y});
  }
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) {
      for (const cv::Point2d& p : *centres) {
        const double d2 = (c - p.x) * (c - p.x) + (r - p.y) * (r - p.y);
        if (d2 < 400) f.at<float>(r, c) += static_cast<float>(200 * std::exp(-d2 / (2 * 16.0)));
      }
    }
  }
  cv::Mat out;
  f.convertTo(out, CV_8U);
  return out;
}

TEST(ExtractorOptionsTest, DefaultsAreValidAndBadFieldsAreNamed) {
  EXPECT_EQ(ExtractorOptions().Validate(), "");
  auto problem = [](auto mutate) {
    ExtractorOptions o;
    mutate(o);
    return o.Validate();
  };
  EXPECT_NE(problem([](ExtractorOptions& o) { o.max_features = 0; }).find("max_features"), std::string::npos);
  EXPECT_NE(problem([](ExtractorOptions& o) { o.orb.max_working_width_px = 10; }).find("orb.max_working_width_px"),
            std::string::npos);
  EXPECT_NE(problem([](ExtractorOptions& o) { o.sift.max_working_width_px = -1; }).find("sift.max_working_width_px"),
            std::string::npos);
  EXPECT_NE(problem([](ExtractorOptions& o) { o.grid_cell_px = -1; }).find("grid_cell_px"), std::string::npos);
  EXPECT_NE(problem([](ExtractorOptions& o) { o.candidate_factor = 0.5; }).find("candidate_factor"), std::string::npos);
  EXPECT_NE(problem([](ExtractorOptions& o) { o.orb.scale_factor = 1.0; }).find("orb.scale_factor"), std::string::npos);
  EXPECT_NE(problem([](ExtractorOptions& o) { o.orb.fast_threshold = 0; }).find("orb.fast_threshold"), std::string::npos);
  EXPECT_NE(problem([](ExtractorOptions& o) { o.sift.contrast_threshold = NAN; }).find("sift.contrast_threshold"),
            std::string::npos);
  ExtractorOptions bad;
  bad.max_features = -3;
  EXPECT_THROW(ExtractFeatures(Texture(64, 64, 1), {}, bad), OptionsError);
}

TEST(ExtractorTest, BadImagesAndMasksAreRejected) {
  const ExtractorOptions o;
  EXPECT_THROW(ExtractFeatures(cv::Mat(), {}, o), std::invalid_argument);
  EXPECT_THROW(ExtractFeatures(cv::Mat(64, 64, CV_32F, cv::Scalar(0)), {}, o), std::invalid_argument);
  EXPECT_THROW(ExtractFeatures(Texture(128, 96, 1), cv::Mat(10, 10, CV_8U, cv::Scalar(1)), o), std::invalid_argument);
}

TEST(ExtractorTest, OrbAndSiftHonourTheCapAndTheDescriptorLayout) {
  const cv::Mat img = Texture(640, 360, 7);
  for (FeatureKind kind : {FeatureKind::kOrb, FeatureKind::kSift}) {
    SCOPED_TRACE(FeatureKindName(kind));
    ExtractorOptions o;
    o.kind = kind;
    o.max_features = 300;
    const FeatureSet f = ExtractFeatures(img, {}, o);
    EXPECT_EQ(f.size(), 300u);  // the texture has far more candidates than the cap
    EXPECT_EQ(f.descriptors.rows(), f.size());
    EXPECT_EQ(f.descriptors.kind, DescriptorKindOf(kind));
    EXPECT_EQ(f.descriptors.dim, kind == FeatureKind::kOrb ? 32 : 128);
    for (const Keypoint& k : f.keypoints) {
      ASSERT_GE(k.x, -0.5f);
      ASSERT_LE(k.x, 639.5f);
      ASSERT_GE(k.y, -0.5f);
      ASSERT_LE(k.y, 359.5f);
      ASSERT_GE(k.angle_deg, 0.0f);  // oriented: rotation invariant
      ASSERT_LT(k.angle_deg, 360.0f);
    }
    if (kind == FeatureKind::kSift) {
      // RootSIFT rows have unit L2 norm and non-negative entries.
      for (size_t i = 0; i < f.size(); ++i) {
        double n2 = 0;
        for (int k = 0; k < 128; ++k) {
          ASSERT_GE(f.descriptors.FloatRow(i)[k], 0.0f);
          n2 += f.descriptors.FloatRow(i)[k] * f.descriptors.FloatRow(i)[k];
        }
        ASSERT_NEAR(n2, 1.0, 1e-4);
      }
    }
    // Deterministic.
    const FeatureSet g = ExtractFeatures(img, {}, o);
    ASSERT_EQ(g.size(), f.size());
    EXPECT_EQ(g.descriptors.data, f.descriptors.data);
  }
}

TEST(ExtractorTest, GridSpreadsKeypointsOverTheImage) {
  // Texture in the left quarter is strong, the rest faint: without the grid
  // nearly everything lands in the strong quarter.
  cv::Mat img = Texture(640, 360, 11);
  cv::Mat right = img(cv::Rect(160, 0, 480, 360));
  right.convertTo(right, -1, 0.25, 96);
  ExtractorOptions o;
  o.max_features = 400;
  o.grid_cell_px = 80;
  auto fraction_left = [&](const FeatureSet& f) {
    size_t n = 0;
    for (const Keypoint& k : f.keypoints) n += k.x < 160;
    return static_cast<double>(n) / f.size();
  };
  const double with_grid = fraction_left(ExtractFeatures(img, {}, o));
  o.grid_cell_px = 0;
  const double without = fraction_left(ExtractFeatures(img, {}, o));
  EXPECT_GT(without, 0.6);
  EXPECT_LT(with_grid, 0.45);  // 2 of 8 columns of cells, if every cell fills up: 0.25
}

TEST(ExtractorTest, MaskExcludesPixels) {
  const cv::Mat img = Texture(640, 360, 5);
  cv::Mat mask(360, 640, CV_8U, cv::Scalar(255));
  mask(cv::Rect(0, 0, 320, 360)).setTo(0);
  for (int width : {0, 320}) {  // full resolution and downscaled
    ExtractorOptions o;
    o.max_features = 500;
    o.orb.max_working_width_px = width;
    const FeatureSet f = ExtractFeatures(img, mask, o);
    ASSERT_GT(f.size(), 100u);
    for (const Keypoint& k : f.keypoints) ASSERT_GE(std::lround(k.x), 320) << "width " << width;
  }
}

TEST(ExtractorTest, DownscaledExtractionReturnsFullResolutionCoordinates) {
  std::vector<cv::Point2d> centres;
  const cv::Mat img = Blobs(640, 360, &centres);
  ExtractorOptions o;
  o.kind = FeatureKind::kSift;
  o.max_features = 1000;
  o.grid_cell_px = 0;
  for (int width : {0, 320}) {
    SCOPED_TRACE(width);
    o.sift.max_working_width_px = width;
    const FeatureSet f = ExtractFeatures(img, {}, o);
    // Each blob centre has a keypoint within 0.25 px (SIFT's sub-pixel
    // extremum); a half-pixel error in the working-to-full mapping fails this.
    int found = 0;
    for (const cv::Point2d& c : centres) {
      double best = 1e9;
      for (const Keypoint& k : f.keypoints) best = std::min(best, std::hypot(k.x - c.x, k.y - c.y));
      found += best < 0.25;
    }
    EXPECT_GE(found, static_cast<int>(centres.size()) - 2) << "of " << centres.size();
  }
}

TEST(ExtractorTest, BatchEqualsSingleFrameExtractionAndReportsLoaderErrors) {
  std::vector<cv::Mat> frames;
  for (int i = 0; i < 5; ++i) frames.push_back(Texture(320, 240, 100 + i));
  ExtractorOptions o;
  o.max_features = 200;
  ExtractionStats stats;
  const std::vector<FeatureSet> batch =
      ExtractFeaturesBatch(frames.size(), 320, 240, [&](size_t i) { return frames[i]; }, {}, o, &stats);
  ASSERT_EQ(batch.size(), frames.size());
  EXPECT_EQ(stats.num_frames, 5u);
  size_t total = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    const FeatureSet single = ExtractFeatures(frames[i], {}, o);
    EXPECT_EQ(batch[i].descriptors.data, single.descriptors.data);
    total += batch[i].size();
  }
  EXPECT_EQ(stats.num_features, total);
  EXPECT_THROW(ExtractFeaturesBatch(
                   3, 320, 240,
                   [&](size_t i) -> cv::Mat {
                     if (i == 1) throw InputError("frame1.png", 0, "cannot decode");
                     return frames[i];
                   },
                   {}, o),
               InputError);
}

TEST(ExtractorTest, FlightFramesAreDecodedAndBadFramesNamed) {
  const std::string dir = testing::MakeTempDir("extractor");
  Flight flight;
  flight.cam.model.width = 640;
  flight.cam.model.height = 360;
  flight.cam.model.fx = flight.cam.model.fy = 500;
  flight.cam.data_dir = dir;
  const cv::Mat img = Texture(640, 360, 9);
  cv::imwrite(dir + "/a.jpg", img, {cv::IMWRITE_JPEG_QUALITY, 95});
  flight.cam.frames.push_back({0, "a.jpg"});
  ExtractorOptions o;
  o.max_features = 300;
  for (int width : {0, 320, 160}) {  // full decode, 1/2 and 1/4 DCT-scaled decode
    o.orb.max_working_width_px = width;
    const std::vector<FeatureSet> f = ExtractFlightFeatures(flight, o);
    ASSERT_EQ(f.size(), 1u);
    EXPECT_GT(f[0].size(), 100u) << width;
    for (const Keypoint& k : f[0].keypoints) ASSERT_LE(k.x, 639.5f);
  }
  // Mask of the wrong size, an undecodable frame and a frame of the wrong size.
  cv::imwrite(dir + "/mask.png", cv::Mat(10, 10, CV_8U, cv::Scalar(255)));
  flight.cam.mask_path = dir + "/mask.png";
  try {
    ExtractFlightFeatures(flight, o);
    FAIL() << "no error for a mask of the wrong size";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), dir + "/mask.png");
  }
  flight.cam.mask_path.clear();
  std::ofstream(dir + "/b.jpg") << "not a jpeg";
  flight.cam.frames.push_back({1, "b.jpg"});
  try {
    ExtractFlightFeatures(flight, o);
    FAIL() << "no error for an undecodable frame";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), dir + "/b.jpg");
  }
  cv::imwrite(dir + "/b.jpg", Texture(320, 180, 1));
  o.orb.max_working_width_px = 0;
  try {
    ExtractFlightFeatures(flight, o);
    FAIL() << "no error for a frame of the wrong size";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), dir + "/b.jpg");
    EXPECT_NE(e.problem().find("640x360"), std::string::npos);
  }
}

}  // namespace
}  // namespace feature
}  // namespace orthofuse
