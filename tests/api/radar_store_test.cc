// The stream's radar store (api/radar_store.h): returns read back across the
// spilled / resident boundary are the ones appended, bit for bit; the
// window bounds what stays in memory; a damaged file is an error naming it.
#include "orthofuse/api/radar_store.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <vector>

#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

// Scan s has 3 + (s % 5) returns with values that name scan and return.
std::vector<RadarPoint> ScanReturns(size_t s) {
  std::vector<RadarPoint> v(3 + s % 5);
  for (size_t i = 0; i < v.size(); ++i) {
    v[i] = {static_cast<float>(s), static_cast<float>(i), 50.0f + 0.25f * static_cast<float>(s),
            -0.5f * static_cast<float>(i), 10.0f + static_cast<float>(s % 7)};
  }
  return v;
}

RadarSensor Settings() {
  RadarSensor r;
  r.rate_hz = 10;
  r.fov_azimuth_deg = 100;
  r.fov_elevation_deg = 40;
  r.min_range_m = 1;
  r.max_range_m = 150;
  return r;
}

// Appends `n` scans to `store`, returning their records (as PushRadarScan keeps them).
std::vector<RadarScan> Fill(api::RadarStore* store, size_t n) {
  std::vector<RadarScan> scans;
  for (size_t s = 0; s < n; ++s) {
    std::vector<RadarPoint> v = ScanReturns(s);
    const size_t n = v.size(), first = store->Append(std::move(v));
    scans.push_back({static_cast<int64_t>(1000 + 100 * s), static_cast<uint32_t>(first),
                     static_cast<uint32_t>(first + n)});
  }
  return scans;
}

void ExpectScans(const RadarSensor& got, const std::vector<RadarScan>& scans, size_t begin, size_t end) {
  ASSERT_EQ(got.scans.size(), end - begin);
  size_t at = 0;
  for (size_t s = begin; s < end; ++s) {
    const std::vector<RadarPoint> want = ScanReturns(s);
    const RadarScan& sc = got.scans[s - begin];
    EXPECT_EQ(sc.t_ns, scans[s].t_ns);
    EXPECT_EQ(sc.begin, at);
    ASSERT_EQ(sc.end - sc.begin, want.size());
    EXPECT_EQ(0, std::memcmp(got.points.data() + sc.begin, want.data(), want.size() * sizeof(RadarPoint)))
        << "scan " << s;
    at += want.size();
  }
  EXPECT_EQ(got.points.size(), at);
}

TEST(RadarStore, WindowedReadsGiveTheAppendedReturns) {
  const std::string dir = testing::MakeTempDir("radar_store");
  const std::string path = dir + "/radar.spill";
  api::RadarStore store;
  store.Open(path, 4);
  const std::vector<RadarScan> scans = Fill(&store, 20);
  EXPECT_EQ(store.num_scans(), 20u);
  EXPECT_EQ(store.spilled_scans(), 16u);
  size_t total = 0, last4 = 0, max5 = 0;
  for (size_t s = 0; s < 20; ++s) total += ScanReturns(s).size();
  for (size_t s = 16; s < 20; ++s) last4 += ScanReturns(s).size();
  for (size_t s = 0; s + 5 <= 20; ++s) {
    size_t w = 0;
    for (size_t k = s; k < s + 5; ++k) w += ScanReturns(k).size();
    max5 = std::max(max5, w);
  }
  EXPECT_EQ(store.num_points(), total);
  EXPECT_EQ(store.resident_points(), last4);
  // The peak: a window plus the scan being appended (spilled right after).
  EXPECT_EQ(store.resident_points_max(), max5);
  EXPECT_EQ(std::filesystem::file_size(path), (total - last4) * sizeof(RadarPoint));

  const RadarSensor settings = Settings();
  ExpectScans(store.Range(settings, scans, 0, 20), scans, 0, 20);
  ExpectScans(store.Range(settings, scans, 14, 18), scans, 14, 18);  // across the boundary
  ExpectScans(store.Range(settings, scans, 3, 7), scans, 3, 7);      // spilled only
  ExpectScans(store.Range(settings, scans, 17, 20), scans, 17, 20);  // resident only
  const RadarSensor part = store.Range(settings, scans, 5, 5);
  EXPECT_TRUE(part.scans.empty());
  EXPECT_EQ(part.fov_azimuth_deg, 100);
  EXPECT_EQ(part.max_range_m, 150);

  // Out of range, or records that do not match the store.
  EXPECT_THROW(store.Range(settings, scans, 3, 21), InputError);
  std::vector<RadarScan> wrong = scans;
  wrong[6].end += 1;
  EXPECT_THAT([&] { store.Range(settings, wrong, 0, 10); },
              ::testing::ThrowsMessage<InputError>(::testing::HasSubstr("scan 6 records")));

  store.Remove();
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_EQ(store.num_points(), 0u);
}

TEST(RadarStore, WindowZeroKeepsEverythingWithoutAFile) {
  const std::string dir = testing::MakeTempDir("radar_store_all");
  api::RadarStore store;
  store.Open(dir + "/radar.spill", 0);
  const std::vector<RadarScan> scans = Fill(&store, 12);
  EXPECT_FALSE(std::filesystem::exists(dir + "/radar.spill"));
  EXPECT_EQ(store.spilled_scans(), 0u);
  EXPECT_EQ(store.resident_points(), store.num_points());
  EXPECT_EQ(store.resident_points_max(), store.num_points());
  ExpectScans(store.Range(Settings(), scans, 0, 12), scans, 0, 12);
}

TEST(RadarStore, DamagedFileIsAnErrorNamingIt) {
  const std::string dir = testing::MakeTempDir("radar_store_damaged");
  const std::string path = dir + "/radar.spill";
  api::RadarStore store;
  store.Open(path, 2);
  const std::vector<RadarScan> scans = Fill(&store, 10);
  {
    // One byte of scan 1's returns changed.
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(ScanReturns(0).size() * sizeof(RadarPoint) + 5));
    f.put('\x7f');
  }
  EXPECT_NO_THROW(store.Range(Settings(), scans, 0, 1));
  EXPECT_THAT([&] { store.Range(Settings(), scans, 0, 4); },
              ::testing::ThrowsMessage<std::runtime_error>(
                  ::testing::HasSubstr("radar spill file " + path + ": scan 1 at offset")));
  std::filesystem::resize_file(path, 10);
  EXPECT_THAT([&] { store.Range(Settings(), scans, 0, 1); },
              ::testing::ThrowsMessage<std::runtime_error>(
                  ::testing::HasSubstr("cannot read the radar spill file " + path)));
  EXPECT_THROW(api::RadarStore().Open(dir + "/no/such/dir/radar.spill", 4), std::runtime_error);
}

}  // namespace
}  // namespace orthofuse
