// The stream's IMU store (api/imu_store.h): samples read back across the
// spilled / resident boundary are the ones appended, bit for bit; the
// window bounds what stays in memory; a damaged or truncated file is an
// error naming it.
#include "orthofuse/api/imu_store.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <vector>

#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

// Sample i at exactly 5 ms steps with values that name it (not representable in
// fewer bits: a float round trip would change them).
ImuSample Sample(size_t i) {
  ImuSample s;
  s.t_ns = 1'700'000'000'000'000'000LL + static_cast<int64_t>(i) * 5'000'000;
  const double x = static_cast<double>(i);
  s.gyro_radps = Eigen::Vector3d(std::sin(x) / 3, std::cos(x) / 7, 1e-7 * x + M_PI);
  s.accel_mps2 = Eigen::Vector3d(0.1 / (x + 1), -9.81 + 1e-9 * x, std::sqrt(x + 2));
  return s;
}

void ExpectSamples(const std::vector<ImuSample>& got, size_t begin, size_t end) {
  ASSERT_EQ(got.size(), end - begin);
  for (size_t i = begin; i < end; ++i) {
    const ImuSample want = Sample(i);
    const ImuSample& g = got[i - begin];
    ASSERT_EQ(g.t_ns, want.t_ns) << i;
    ASSERT_EQ(g.gyro_radps, want.gyro_radps) << i;
    ASSERT_EQ(g.accel_mps2, want.accel_mps2) << i;
  }
}

TEST(ApiImuStore, RoundTripBitForBitWithABoundedWindow) {
  const std::string dir = testing::MakeTempDir("api_imu_store");
  const std::string path = dir + "/imu.spill";
  api::ImuStore store;
  store.Open(path, 2.0);  // 2 s = 400 samples resident (+ up to a block)
  const size_t n = 3000;  // 15 s
  for (size_t i = 0; i < n; ++i) {
    store.Append(Sample(i));
    // The resident samples cover at most the window plus a block.
    ASSERT_LE(store.resident(), 400 + api::ImuStore::kBlockSamples + 1);
  }
  EXPECT_EQ(store.size(), n);
  EXPECT_EQ(store.last_t_ns(), Sample(n - 1).t_ns);
  // Whole blocks of 200 whose last sample is > 2 s before the latest.
  EXPECT_EQ(store.spilled(), 2400u);
  EXPECT_EQ(store.resident(), 600u);
  EXPECT_LE(store.resident_max(), 601u);
  EXPECT_EQ(std::filesystem::file_size(path), 2400u * api::ImuStore::kSampleBytes);
  ExpectSamples(store.Range(), 0, n);
  // Ranges by time: inside the file, across the boundary, resident only.
  ExpectSamples(store.Range(Sample(150).t_ns, Sample(450).t_ns), 150, 451);
  ExpectSamples(store.Range(Sample(2300).t_ns, Sample(2500).t_ns), 2300, 2501);
  ExpectSamples(store.Range(Sample(2700).t_ns), 2700, n);
  ExpectSamples(store.Range(Sample(2700).t_ns - 1, Sample(2700).t_ns + 1), 2700, 2701);
  EXPECT_TRUE(store.Range(Sample(n).t_ns).empty());
  EXPECT_GT(store.read_s(), 0.0);
  store.Remove();
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_EQ(store.size(), 0u);

  // 0: all in memory, no file.
  api::ImuStore all;
  all.Open(dir + "/none.spill", 0);
  for (size_t i = 0; i < n; ++i) all.Append(Sample(i));
  EXPECT_EQ(all.spilled(), 0u);
  EXPECT_EQ(all.resident_max(), n);
  EXPECT_FALSE(std::filesystem::exists(dir + "/none.spill"));
  ExpectSamples(all.Range(), 0, n);
}

TEST(ApiImuStore, DamagedOrTruncatedFileIsAnErrorNamingIt) {
  const std::string dir = testing::MakeTempDir("api_imu_store_damaged");
  const std::string path = dir + "/imu.spill";
  api::ImuStore store;
  store.Open(path, 1.0);
  for (size_t i = 0; i < 1200; ++i) store.Append(Sample(i));
  ASSERT_EQ(store.spilled(), 800u);
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(200 * api::ImuStore::kSampleBytes + 100);  // the second block
    const char junk = 0x5a;
    f.write(&junk, 1);
  }
  ExpectSamples(store.Range(Sample(0).t_ns, Sample(199).t_ns), 0, 200);  // the first block is fine
  EXPECT_THAT([&] { store.Range(); },
              ::testing::ThrowsMessage<std::runtime_error>(::testing::AllOf(
                  ::testing::HasSubstr("IMU spill file " + path), ::testing::HasSubstr("corrupt"))));
  std::filesystem::resize_file(path, 500 * api::ImuStore::kSampleBytes);
  EXPECT_THAT([&] { store.Range(Sample(700).t_ns); },
              ::testing::ThrowsMessage<std::runtime_error>(
                  ::testing::HasSubstr("cannot read the IMU spill file " + path)));
}

}  // namespace
}  // namespace orthofuse
