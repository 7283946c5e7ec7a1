#include "orthofuse/ortho/frame_image.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>
#include <thread>
#include <vector>

#include "ortho/noise_frames.h"
#include "orthofuse/ortho/frame_cache.h"
#include "orthofuse/ortho/opencv_frames.h"
#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

TEST(FrameImage, FramesFromFlightDecodesFromDisk) {
  const std::string dir = testing::MakeTempDir("frames");
  const CameraSensor cam = testing::WriteNoiseFrames(dir, 3, 64, 40, "png");
  const ortho::FrameSource src = ortho::FramesFromFlight(cam);
  ASSERT_EQ(src.num_frames, 3u);
  for (size_t i = 0; i < 3; ++i) {
    const ortho::FrameImage f = src.load(i);
    ASSERT_EQ(f.width, 64);
    ASSERT_EQ(f.height, 40);
    ASSERT_EQ(f.channels, 3);
    const cv::Mat expected = testing::NoiseImage(64, 40, static_cast<int>(i));
    EXPECT_EQ(cv::norm(ortho::MatView(f), expected, cv::NORM_INF), 0.0);  // PNG: lossless
    const ortho::FrameImage r = src.load_reduced(i);
    EXPECT_EQ(r.width, 8);
    EXPECT_EQ(r.height, 5);
  }
  EXPECT_TRUE(src.mask.empty());
}

// Decoded frames go into recycled buffers: the second frame reuses the first's.
TEST(FrameImage, DecodeBuffersAreRecycled) {
  const std::string dir = testing::MakeTempDir("frames");
  const ortho::FrameSource src = ortho::FramesFromFlight(testing::WriteNoiseFrames(dir, 2, 64, 40, "png"));
  const uint8_t* first = nullptr;
  {
    const ortho::FrameImage a = src.load(0);
    first = a.data;
  }
  const ortho::FrameImage b = src.load(1);
  EXPECT_EQ(b.data, first);
  const ortho::FrameImage c = src.load(0);  // b still alive: a new buffer
  EXPECT_NE(c.data, b.data);
  EXPECT_EQ(cv::norm(ortho::MatView(b), testing::NoiseImage(64, 40, 1), cv::NORM_INF), 0.0);
}

TEST(FrameImage, ErrorsNameTheFile) {
  const std::string dir = testing::MakeTempDir("frames");
  CameraSensor cam = testing::WriteNoiseFrames(dir, 2, 64, 40, "png");
  cam.model.width = 80;  // the files are 64 wide
  cam.frames.push_back({2, "missing.png"});
  const ortho::FrameSource src = ortho::FramesFromFlight(cam);
  try {
    src.load(0);
    ADD_FAILURE() << "wrong size accepted";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr(dir + "/0.png: frame is 64x40, the camera model says 80x40"));
  }
  try {
    src.load(2);
    ADD_FAILURE() << "missing file accepted";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr(dir + "/missing.png: cannot open"));
  }
  cam.model.width = 64;
  cam.mask_path = dir + "/mask.png";
  cv::imwrite(cam.mask_path, cv::Mat(10, 10, CV_8UC1, cv::Scalar(255)));
  try {
    ortho::FramesFromFlight(cam);
    ADD_FAILURE() << "wrong mask accepted";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr(cam.mask_path + ": mask is 10x10, the camera is 64x40"));
  }
  cv::imwrite(cam.mask_path, cv::Mat(40, 64, CV_8UC1, cv::Scalar(255)));
  const ortho::FrameSource with_mask = ortho::FramesFromFlight(cam);
  EXPECT_EQ(with_mask.mask.width, 64);
  EXPECT_EQ(with_mask.mask.channels, 1);
}

TEST(FrameImage, CopyAndMatAdapters) {
  const cv::Mat m = testing::NoiseImage(7, 5, 3);
  const ortho::FrameImage wrapped = ortho::FrameImageFromMat(m);
  EXPECT_EQ(wrapped.data, m.data);  // no copy
  const ortho::FrameImage copy = ortho::FrameImage::Copy(7, 5, 3, m.data, m.step[0]);
  EXPECT_NE(copy.data, m.data);
  EXPECT_EQ(cv::norm(ortho::MatView(copy), m, cv::NORM_INF), 0.0);
  EXPECT_TRUE(ortho::FrameImageFromMat(cv::Mat(3, 3, CV_32F)).empty());
  EXPECT_TRUE(ortho::MatView(ortho::FrameImage()).empty());
}

using Cache = ortho::internal::LruFrameCache<int>;

TEST(LruFrameCache, EvictsLeastRecentlyUsedIdleFrames) {
  std::atomic<int> loads{0};
  Cache cache(2, [&](size_t i) {
    ++loads;
    return std::make_shared<const int>(static_cast<int>(i));
  });
  EXPECT_EQ(*cache.Get(0), 0);
  EXPECT_EQ(*cache.Get(1), 1);
  EXPECT_EQ(*cache.Get(0), 0);  // hit
  EXPECT_EQ(loads, 2);
  EXPECT_EQ(*cache.Get(2), 2);  // evicts 1, the least recently used
  EXPECT_EQ(cache.size(), 2u);
  EXPECT_EQ(*cache.Get(0), 0);
  EXPECT_EQ(loads, 3);
  EXPECT_EQ(*cache.Get(1), 1);
  EXPECT_EQ(loads, 4);
  EXPECT_EQ(cache.loads(), 4u);
}

// With a NextUse oracle the cache evicts the idle frame needed furthest
// ahead (Belady): on the cyclic sequence 0 1 2 0 1 2 0 1 2 with room for 2,
// LRU evicts exactly the frame needed next and loads on every access (9),
// Belady loads 0 1 2, then 1 (evicting 0, next at 6, rather than 2, next at
// 5), 0, 2: 6 loads, the optimum.
TEST(LruFrameCache, WithNextUseEvictsTheFrameNeededFurthestAhead) {
  const std::vector<size_t> seq = {0, 1, 2, 0, 1, 2, 0, 1, 2};
  size_t pos = 0;  // index in seq of the access being made
  auto next_use = [&](size_t frame) {
    for (size_t p = pos; p < seq.size(); ++p) {
      if (seq[p] == frame) return p;
    }
    return Cache::kNever;
  };
  std::vector<size_t> loaded;
  auto loader = [&](size_t i) {
    loaded.push_back(i);
    return std::make_shared<const int>(static_cast<int>(i));
  };
  Cache belady(2, loader, next_use);
  for (pos = 0; pos < seq.size(); ++pos) EXPECT_EQ(*belady.Get(seq[pos]), static_cast<int>(seq[pos]));
  EXPECT_EQ(belady.loads(), 6u);
  EXPECT_EQ(loaded, (std::vector<size_t>{0, 1, 2, 1, 0, 2}));
  EXPECT_LE(belady.size(), 2u);
  loaded.clear();
  Cache lru(2, loader);
  for (pos = 0; pos < seq.size(); ++pos) lru.Get(seq[pos]);
  EXPECT_EQ(lru.loads(), 9u);
  // Frames in use stay whatever their next use; among equal next uses
  // (here: never again) the most recently used goes first.
  pos = seq.size();
  Cache held(2, loader, next_use);
  Cache::Ptr p0 = held.Get(0), p1 = held.Get(1);
  held.Get(2);
  EXPECT_EQ(held.size(), 3u);  // 0 and 1 in use
  p1.reset();
  p0.reset();
  held.Get(2);  // a hit; 0, 1, 2 idle, none needed again: 2 (the most recent) goes
  EXPECT_EQ(held.size(), 2u);
  loaded.clear();
  held.Get(1);
  held.Get(0);
  EXPECT_TRUE(loaded.empty());
  held.Get(2);
  EXPECT_EQ(loaded, (std::vector<size_t>{2}));
}

TEST(LruFrameCache, NeverEvictsFramesInUse) {
  Cache cache(1, [](size_t i) { return std::make_shared<const int>(static_cast<int>(i)); });
  const Cache::Ptr a = cache.Get(0), b = cache.Get(1), c = cache.Get(2);
  EXPECT_EQ(cache.size(), 3u);  // all held
  const Cache::Ptr again = cache.Get(0);
  EXPECT_EQ(again.get(), a.get());
}

// Many threads asking for the same frames: each is loaded once, waiters get
// the loaded one; GetUnlessLoading does not wait.
TEST(LruFrameCache, ConcurrentGetsLoadEachFrameOnce) {
  std::atomic<int> loads{0};
  Cache cache(100, [&](size_t i) {
    ++loads;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    return std::make_shared<const int>(static_cast<int>(i));
  });
  std::vector<std::thread> threads;
  std::atomic<int> wrong{0};
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < 10; ++k) {
        const size_t i = (k + t) % 5;
        if (*cache.Get(i) != static_cast<int>(i)) ++wrong;
      }
    });
  }
  for (std::thread& th : threads) th.join();
  EXPECT_EQ(wrong, 0);
  EXPECT_EQ(loads, 5);

  Cache slow(4, [](size_t i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    return std::make_shared<const int>(static_cast<int>(i));
  });
  std::thread loader([&] { slow.Get(7); });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(slow.GetUnlessLoading(7), nullptr);  // being loaded by the other thread
  loader.join();
  EXPECT_EQ(*slow.GetUnlessLoading(7), 7);
}

TEST(LruFrameCache, LoaderErrorsReachEveryCallerAndAreNotCached) {
  std::atomic<int> calls{0};
  Cache cache(4, [&](size_t i) -> Cache::Ptr {
    if (++calls == 1) throw std::runtime_error("frame " + std::to_string(i) + " unreadable");
    return std::make_shared<const int>(static_cast<int>(i));
  });
  EXPECT_THROW(cache.Get(3), std::runtime_error);
  EXPECT_EQ(*cache.Get(3), 3);  // retried
  EXPECT_EQ(calls, 2);
}

}  // namespace
}  // namespace orthofuse
