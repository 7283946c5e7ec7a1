// ortho::FramePrefetcher: the same pixels as the wrapped source whatever the
// request order, a bounded window, decode errors reported by the loader call
// that asks for the frame, and a clean stop mid-prefetch. NorthFirstFrameOrder
// on hand-made poses.
#include "orthofuse/ortho/frame_prefetch.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <fstream>
#include <mutex>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <thread>
#include <vector>

#include "ortho/noise_frames.h"
#include "orthofuse/ortho/opencv_frames.h"
#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;
using Clock = std::chrono::steady_clock;

std::vector<size_t> Iota(size_t n) {
  std::vector<size_t> v(n);
  std::iota(v.begin(), v.end(), size_t{0});
  return v;
}

bool SamePixels(const ortho::FrameImage& a, const ortho::FrameImage& b) {
  if (a.width != b.width || a.height != b.height || a.channels != b.channels) return false;
  return cv::norm(ortho::MatView(a), ortho::MatView(b), cv::NORM_INF) == 0.0;
}

// Polls `done` for up to 10 s (a loaded machine may run the thread late).
template <typename Pred>
bool WaitFor(Pred done) {
  const auto end = Clock::now() + std::chrono::seconds(10);
  while (!done()) {
    if (Clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return true;
}

// Counts the wrapped loader's calls per frame.
struct CountingSource {
  ortho::FrameSource source;
  std::shared_ptr<std::vector<std::atomic<int>>> full, reduced;
};
CountingSource Counting(ortho::FrameSource base) {
  CountingSource c;
  c.full = std::make_shared<std::vector<std::atomic<int>>>(base.num_frames);
  c.reduced = std::make_shared<std::vector<std::atomic<int>>>(base.num_frames);
  c.source = base;
  auto full = c.full, reduced = c.reduced;
  c.source.load = [base, full](size_t i) {
    ++(*full)[i];
    return base.load(i);
  };
  c.source.load_reduced = [base, reduced](size_t i) {
    ++(*reduced)[i];
    return base.load_reduced(i);
  };
  return c;
}

TEST(FramePrefetcher, SamePixelsAsThePlainSourceInAnyRequestOrder) {
  const std::string dir = testing::MakeTempDir("prefetch");
  const int n = 12;
  const ortho::FrameSource plain = ortho::FramesFromFlight(testing::WriteNoiseFrames(dir, n, 96, 64, "jpg"));
  std::vector<ortho::FrameImage> want(n), want_reduced(n);
  for (int i = 0; i < n; ++i) {
    want[i] = plain.load(i);
    want_reduced[i] = plain.load_reduced(i);
  }
  ASSERT_EQ(want_reduced[0].width, 12);
  std::mt19937 rng(5);
  for (int trial = 0; trial < 4; ++trial) {
    SCOPED_TRACE(trial);
    // Prefetch order: a shuffle; requests: another shuffle, at once (racing
    // the thread) for even trials, after the thread is done for odd ones.
    std::vector<size_t> order = Iota(n), requests = Iota(n);
    std::shuffle(order.begin(), order.end(), rng);
    std::shuffle(requests.begin(), requests.end(), rng);
    CountingSource counted = Counting(plain);
    ortho::FramePrefetchOptions po;
    po.window = n;
    ortho::FramePrefetcher prefetch(counted.source, order, order, po);
    const ortho::FrameSource src = prefetch.source();
    EXPECT_EQ(src.num_frames, static_cast<size_t>(n));
    if (trial % 2) {
      ASSERT_TRUE(WaitFor([&] { return prefetch.stats().full_decoded == static_cast<size_t>(n); }));
    }
    for (size_t i : requests) {
      EXPECT_TRUE(SamePixels(src.load_reduced(i), want_reduced[i])) << i;
      EXPECT_TRUE(SamePixels(src.load(i), want[i])) << i;
    }
    // A second request of a frame handed over decodes it again (the
    // prefetcher hands each frame over once).
    EXPECT_TRUE(SamePixels(src.load(requests[0]), want[requests[0]]));
    prefetch.Stop();
    const ortho::FramePrefetchStats s = prefetch.stats();
    // Every frame decoded once by the thread or by the request, never both.
    for (int i = 0; i < n; ++i) {
      EXPECT_EQ((*counted.full)[i], 1 + (static_cast<size_t>(i) == requests[0])) << i;
      EXPECT_EQ((*counted.reduced)[i], 1) << i;
    }
    EXPECT_EQ(s.full_handed + s.full_self, static_cast<size_t>(n) + 1);
    EXPECT_EQ(s.reduced_handed + s.reduced_self, static_cast<size_t>(n));
    if (trial % 2) {
      EXPECT_EQ(s.full_handed, static_cast<size_t>(n));  // all prefetched
      EXPECT_EQ(s.reduced_handed, static_cast<size_t>(n));
    }
  }
}

TEST(FramePrefetcher, BoundsItsWindowCountingFramesInUse) {
  const std::string dir = testing::MakeTempDir("prefetch");
  const int n = 10;
  CountingSource counted =
      Counting(ortho::FramesFromFlight(testing::WriteNoiseFrames(dir, n, 64, 48, "jpg")));
  ortho::FramePrefetchOptions po;
  po.window = 3;
  ortho::FramePrefetcher prefetch(counted.source, Iota(n), {}, po);
  const ortho::FrameSource src = prefetch.source();
  ASSERT_TRUE(WaitFor([&] { return prefetch.stats().full_decoded == 3; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(prefetch.stats().full_decoded, 3u);  // the window is full: the thread waits
  {
    // Handed over and still in use: still in the window.
    const ortho::FrameImage f0 = src.load(0);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    EXPECT_EQ(prefetch.stats().full_decoded, 3u);
    EXPECT_EQ(prefetch.stats().full_handed, 1u);
  }
  // Dropped: one more frame.
  ASSERT_TRUE(WaitFor([&] { return prefetch.stats().full_decoded == 4; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(prefetch.stats().full_decoded, 4u);
  // Requests of every frame in order, each dropped at once: the thread keeps
  // at most 3 alive and runs ahead of the requests.
  for (size_t i = 1; i < static_cast<size_t>(n); ++i) src.load(i);
  prefetch.Stop();
  const ortho::FramePrefetchStats s = prefetch.stats();
  EXPECT_EQ(s.full_alive_max, 3u);
  EXPECT_EQ(s.full_handed + s.full_self, static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) EXPECT_EQ((*counted.full)[i], 1) << i;  // none decoded twice

  // A byte budget of two frames: two decoded, not three.
  const size_t frame_bytes = 64 * 48 * 3;
  ortho::FramePrefetchOptions pb;
  pb.window = 8;
  pb.max_bytes = 2 * frame_bytes;
  ortho::FramePrefetcher by_bytes(ortho::FramesFromFlight(testing::WriteNoiseFrames(dir, n, 64, 48, "jpg")),
                                  Iota(n), {}, pb);
  ASSERT_TRUE(WaitFor([&] { return by_bytes.stats().full_decoded == 2; }));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(by_bytes.stats().full_decoded, 2u);
  EXPECT_EQ(by_bytes.stats().bytes_alive_max, 2 * frame_bytes);
}

TEST(FramePrefetcher, AnUndecodableFrameIsReportedByItsLoaderCall) {
  const std::string dir = testing::MakeTempDir("prefetch");
  const int n = 5;
  CameraSensor cam = testing::WriteNoiseFrames(dir, n, 64, 48, "jpg");
  std::ofstream(dir + "/2.jpg") << "not a JPEG";
  const ortho::FrameSource plain = ortho::FramesFromFlight(cam);
  // The plain source too (it used to return the pooled buffer's previous
  // pixels: imdecode leaves its output untouched on data of no known format).
  plain.load(0);
  EXPECT_THROW(plain.load(2), InputError);
  EXPECT_THROW(plain.load_reduced(2), InputError);
  ortho::FramePrefetcher prefetch(ortho::FramesFromFlight(cam), Iota(n), Iota(n), {});
  const ortho::FrameSource src = prefetch.source();
  ASSERT_TRUE(WaitFor([&] { return prefetch.stats().full_decoded == static_cast<size_t>(n); }));
  EXPECT_EQ(prefetch.stats().reduced_decoded, static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    if (i == 2) continue;
    EXPECT_TRUE(SamePixels(src.load(i), plain.load(i))) << i;  // the others are fine
  }
  for (bool reduced : {false, true}) {
    SCOPED_TRACE(reduced);
    try {
      reduced ? src.load_reduced(2) : src.load(2);
      ADD_FAILURE() << "undecodable frame accepted";
    } catch (const InputError& e) {
      EXPECT_THAT(e.what(), HasSubstr(dir + "/2.jpg: cannot decode the frame image"));
    }
    // Asked again: the same error (decoded again by the wrapped loader).
    EXPECT_THROW(reduced ? src.load_reduced(2) : src.load(2), InputError);
  }
  EXPECT_EQ(prefetch.stats().full_handed, static_cast<size_t>(n));  // the error was the thread's
}

// A request for the frame the thread is decoding waits for that decode
// instead of decoding it a second time.
TEST(FramePrefetcher, ARequestWaitsForTheDecodeInProgress) {
  std::mutex mutex;
  std::condition_variable cv;
  bool entered = false, release = false;
  std::atomic<int> loads{0};
  ortho::FrameSource slow;
  slow.num_frames = 2;
  slow.load = [&](size_t i) {
    ++loads;
    std::unique_lock<std::mutex> lock(mutex);
    entered = true;
    cv.notify_all();
    cv.wait(lock, [&] { return release; });
    const cv::Mat m = testing::NoiseImage(8, 4, static_cast<int>(i));
    return ortho::FrameImageFromMat(m);
  };
  ortho::FramePrefetcher prefetch(slow, {1}, {}, {});
  {
    std::unique_lock<std::mutex> lock(mutex);
    ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(10), [&] { return entered; }));
  }
  ortho::FrameImage got;
  std::thread request([&] { got = prefetch.source().load(1); });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  {
    std::lock_guard<std::mutex> lock(mutex);
    release = true;
  }
  cv.notify_all();
  request.join();
  EXPECT_EQ(loads, 1);  // not decoded again by the request
  EXPECT_TRUE(SamePixels(got, ortho::FrameImageFromMat(testing::NoiseImage(8, 4, 1))));
  EXPECT_EQ(prefetch.stats().full_handed, 1u);
}

// Dropped while the thread is decoding (a loader of 30 ms per frame, 200
// frames): the destructor returns after the decode in progress, and the
// source stays usable.
TEST(FramePrefetcher, DroppedMidPrefetchStopsCleanly) {
  std::atomic<int> loads{0};
  ortho::FrameSource slow;
  slow.num_frames = 200;
  slow.load = [&loads](size_t i) {
    ++loads;
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    return ortho::FrameImageFromMat(testing::NoiseImage(8, 4, static_cast<int>(i)));
  };
  ortho::FrameSource after;
  double destroy_s = 0;
  {
    ortho::FramePrefetchOptions po;
    po.window = 200;
    auto prefetch = std::make_unique<ortho::FramePrefetcher>(slow, Iota(200), std::vector<size_t>{}, po);
    after = prefetch->source();
    ASSERT_TRUE(WaitFor([&] { return loads >= 2; }));
    const auto t0 = Clock::now();
    prefetch.reset();
    destroy_s = std::chrono::duration<double>(Clock::now() - t0).count();
  }
  EXPECT_LT(destroy_s, 1.0);  // at most one 30 ms decode to finish, not the 200 frames' 6 s
  const int at_stop = loads;
  EXPECT_LT(at_stop, 100);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(loads, at_stop);  // the thread is gone
  // The frames it held were dropped: asked now, frame 0 is decoded again.
  EXPECT_TRUE(SamePixels(after.load(0), ortho::FrameImageFromMat(testing::NoiseImage(8, 4, 0))));
  EXPECT_EQ(loads, at_stop + 1);
}

TEST(FramePrefetcher, RejectsASourceWithoutLoaderAndAnEmptyWindow) {
  EXPECT_THROW(ortho::FramePrefetcher(ortho::FrameSource(), {}, {}, {}), OptionsError);
  ortho::FrameSource s;
  s.num_frames = 1;
  s.load = [](size_t) { return ortho::FrameImageFromMat(testing::NoiseImage(4, 4, 0)); };
  ortho::FramePrefetchOptions po;
  po.window = 0;
  EXPECT_THROW(ortho::FramePrefetcher(s, {0}, {}, po), OptionsError);
}

// Frames decoded earlier are handed over once, in place of the wrapped
// loaders' decode; the others (and a second request) come from the wrapped
// source; a null DecodedFrames leaves the source as it is.
TEST(WithDecodedFrames, HandsEachDecodedFrameOverOnce) {
  const std::string dir = testing::MakeTempDir("decoded_frames");
  const ortho::FrameSource plain = ortho::FramesFromFlight(testing::WriteNoiseFrames(dir, 3, 32, 16, "jpg"));
  auto decoded = std::make_shared<ortho::DecodedFrames>();
  // Marked pixels (not frame 1's), so the test sees which path served it.
  const ortho::FrameImage marked = ortho::FrameImageFromMat(testing::NoiseImage(32, 16, 99));
  decoded->full[1] = marked;
  decoded->reduced[2] = ortho::FrameImageFromMat(testing::NoiseImage(4, 2, 98));
  const ortho::FrameSource src = ortho::WithDecodedFrames(plain, decoded);
  EXPECT_TRUE(SamePixels(src.load(1), marked));
  EXPECT_TRUE(SamePixels(src.load(1), plain.load(1)));  // taken once: now decoded
  EXPECT_TRUE(SamePixels(src.load(0), plain.load(0)));
  EXPECT_TRUE(SamePixels(src.load_reduced(2), ortho::FrameImageFromMat(testing::NoiseImage(4, 2, 98))));
  EXPECT_TRUE(SamePixels(src.load_reduced(2), plain.load_reduced(2)));
  EXPECT_EQ(decoded->full_taken, 1u);
  EXPECT_EQ(decoded->reduced_taken, 1u);
  EXPECT_TRUE(decoded->full.empty());
  const ortho::FrameSource same = ortho::WithDecodedFrames(plain, nullptr);
  EXPECT_TRUE(SamePixels(same.load(2), plain.load(2)));
}

// Nadir cameras (camera z down, x east, y south) at 60 m over z = 0, a
// 100 x 50 px camera with f = 100 px: the footprint reaches 0.25 * 60 = 15 m
// north of the centre. Frame 3 is tilted
// 5 deg to the north: its footprint reaches 20.7 m north of its centre, so
// further north than frame 0's, though its centre is south of it.
TEST(NorthFirstFrameOrder, ByTheNorthmostFootprintCorner) {
  CameraModel cam;
  cam.width = 100;
  cam.height = 50;
  cam.fx = cam.fy = 100;
  cam.cx = 49.5;
  cam.cy = 24.5;
  const Eigen::Quaterniond nadir(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()));
  auto at = [&](double y, double tilt_deg = 0) {
    const Eigen::Quaterniond tilt(Eigen::AngleAxisd(tilt_deg * M_PI / 180, Eigen::Vector3d::UnitX()));
    return Rigid3d(tilt * nadir, Eigen::Vector3d(0, y, 60));
  };
  std::vector<Rigid3d> poses = {at(0), at(10), at(-5), at(-3, 5), at(10), at(0)};
  poses[5].translation.x() = std::nan("");  // not registered: left out
  const std::vector<size_t> order = ortho::NorthFirstFrameOrder(cam, poses, nullptr, 0.0);
  EXPECT_EQ(order, (std::vector<size_t>{1, 4, 3, 0, 2}));
  // The terrain height under the camera moves the footprint: frame 1 over a
  // hill 40 m high sees only 5 m north of its centre, frame 0 over z = 0 15 m.
  const std::vector<Rigid3d> two = {at(0), at(12)};
  auto hill = [](double, double y) { return y > 6 ? 40.0 : 0.0; };
  EXPECT_EQ(ortho::NorthFirstFrameOrder(cam, two, hill, 0.0), (std::vector<size_t>{1, 0}));  // 17 > 15
  const std::vector<Rigid3d> two_b = {at(0), at(9)};
  EXPECT_EQ(ortho::NorthFirstFrameOrder(cam, two_b, hill, 0.0), (std::vector<size_t>{0, 1}));  // 15 > 14
  // No ground height anywhere: nothing can be ordered.
  EXPECT_TRUE(ortho::NorthFirstFrameOrder(cam, two, nullptr, std::nan("")).empty());
}

}  // namespace
}  // namespace orthofuse
