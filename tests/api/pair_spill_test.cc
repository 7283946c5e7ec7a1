// The streaming API's pair spill (StreamConfig::resident_pair_frames,
// api::PairSpill): the file's records round-trip bit for bit and a damaged
// one is an error naming the file; a stream that keeps only the latest
// pairs' matches in memory gives the result of one that keeps them all.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>
#include <vector>

#include "orthofuse/api/pair_spill.h"
#include "orthofuse/api/replay.h"
#include "orthofuse/orthofuse.h"
#include "orthofuse/sensor/flight_io.h"
#include "orthofuse/util/text.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace {

// An integer field of report.json ("matches": 4800), -1 when absent.
long ReportCount(const std::string& report_path, const std::string& key) {
  const std::string text = ReadTextFile(report_path);
  const std::string needle = "\"" + key + "\": ";
  const size_t at = text.find(needle);
  if (at == std::string::npos) return -1;
  return std::stol(text.substr(at + needle.size()));
}

bool SameBits(const matching::PairMatches& a, const matching::PairMatches& b) {
  return a.frame_a == b.frame_a && a.frame_b == b.frame_b && a.matches.size() == b.matches.size() &&
         std::memcmp(a.matches.data(), b.matches.data(), a.matches.size() * sizeof(matching::FeatureMatch)) == 0 &&
         a.num_candidates == b.num_candidates && a.num_putative == b.num_putative && a.verified == b.verified &&
         std::memcmp(a.b_from_a_rotation.data(), b.b_from_a_rotation.data(), 9 * sizeof(double)) == 0 &&
         std::memcmp(a.b_from_a_direction.data(), b.b_from_a_direction.data(), 3 * sizeof(double)) == 0 &&
         std::memcmp(&a.match_seconds, &b.match_seconds, sizeof(double)) == 0 &&
         std::memcmp(&a.verify_seconds, &b.verify_seconds, sizeof(double)) == 0;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(ApiPairSpill, Crc32IsTheIeeeCrc) {
  // The standard check value of CRC-32/ISO-HDLC (zlib's crc32).
  EXPECT_EQ(Crc32("123456789", 9), 0xCBF43926u);
  EXPECT_EQ(Crc32("6789", 4, Crc32("12345", 5)), 0xCBF43926u);  // continued
  EXPECT_EQ(Crc32("", 0), 0u);
  // The 8-bytes-per-step loop against the bit-by-bit definition, at every
  // length and alignment around its step (and a long buffer), continued
  // from an odd split.
  auto bitwise = [](const unsigned char* p, size_t n) {
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; ++i) {
      c ^= p[i];
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    }
    return ~c;
  };
  std::vector<unsigned char> bytes(100000);
  uint32_t x = 12345;
  for (unsigned char& b : bytes) b = static_cast<unsigned char>((x = x * 1103515245u + 12345u) >> 16);
  for (size_t offset = 0; offset < 8; ++offset) {
    for (size_t n = 0; n < 40; ++n) ASSERT_EQ(Crc32(bytes.data() + offset, n), bitwise(bytes.data() + offset, n));
  }
  EXPECT_EQ(Crc32(bytes.data(), bytes.size()), bitwise(bytes.data(), bytes.size()));
  EXPECT_EQ(Crc32(bytes.data() + 37, bytes.size() - 37, Crc32(bytes.data(), 37)), bitwise(bytes.data(), bytes.size()));
}

TEST(ApiPairSpill, RoundTripAndErrorsNameTheFile) {
  const std::string dir = testing::MakeTempDir("api_pair_spill");
  const std::string path = dir + "/pairs.spill";
  matching::PairMatches verified;
  verified.frame_a = 3;
  verified.frame_b = 7;
  for (uint32_t i = 0; i < 250; ++i) verified.matches.push_back({i * 3, i * 5 + 1, 0.25f * static_cast<float>(i)});
  verified.num_candidates = 900;
  verified.num_putative = 400;
  verified.verified = true;
  verified.b_from_a_rotation = Eigen::AngleAxisd(0.1, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  verified.b_from_a_direction = Eigen::Vector3d(0.6, -0.8, 1e-17);
  verified.match_seconds = 0.0123;
  verified.verify_seconds = 1.0 / 3.0;
  matching::PairMatches rejected;  // no matches, not verified
  rejected.frame_a = 4;
  rejected.frame_b = 9;
  rejected.num_candidates = 12;

  api::PairSpill spill;
  spill.Open(path);
  const api::PairSpill::Entry ev = spill.Append(verified);
  const api::PairSpill::Entry er = spill.Append(rejected);
  EXPECT_EQ(ev.offset, 0u);
  EXPECT_EQ(ev.bytes, 144u + 250 * 12);
  EXPECT_EQ(er.offset, ev.bytes);
  EXPECT_EQ(er.bytes, 144u);
  EXPECT_EQ(spill.size(), ev.bytes + er.bytes);
  EXPECT_EQ(std::filesystem::file_size(path), spill.size());
  EXPECT_TRUE(SameBits(spill.Read(4, 9, er), rejected));
  EXPECT_TRUE(SameBits(spill.Read(3, 7, ev), verified));
  EXPECT_FALSE(SameBits(spill.Read(4, 9, er), verified));

  // Another pair's record, a record's middle, a flipped match byte, a cut file.
  EXPECT_THAT(ErrorOf([&] { spill.Read(3, 8, ev); }),
              ::testing::AllOf(::testing::HasSubstr(path), ::testing::HasSubstr("pair (3, 8) at offset 0"),
                               ::testing::HasSubstr("another pair")));
  api::PairSpill::Entry inside = ev;
  inside.offset += 144;
  EXPECT_THAT(ErrorOf([&] { spill.Read(3, 7, inside); }),
              ::testing::AllOf(::testing::HasSubstr(path), ::testing::HasSubstr("corrupt")));
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(144 + 100 * 12 + 4);  // match 100's b
    f.put('\x7f');
  }
  EXPECT_THAT(ErrorOf([&] { spill.Read(3, 7, ev); }),
              ::testing::AllOf(::testing::HasSubstr(path), ::testing::HasSubstr("CRC mismatch")));
  EXPECT_TRUE(SameBits(spill.Read(4, 9, er), rejected));  // the other record is intact
  std::filesystem::resize_file(path, ev.bytes + 100);     // the second record cut short
  EXPECT_THAT(ErrorOf([&] { spill.Read(4, 9, er); }),
              ::testing::AllOf(::testing::HasSubstr("cannot read the pair spill file " + path),
                               ::testing::HasSubstr("at offset " + std::to_string(er.offset)),
                               ::testing::HasSubstr("ends at byte " + std::to_string(ev.bytes + 100))));
  spill.Remove();
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_FALSE(spill.is_open());

  api::PairSpill nowhere;
  EXPECT_THAT(ErrorOf([&] { nowhere.Open(dir + "/missing/pairs.spill"); }),
              ::testing::HasSubstr("cannot create the pair spill file " + dir + "/missing/pairs.spill"));
}

// Streams the flight (frames pushed as fast as they come) and finishes.
Result StreamFlight(const Options& options, const Flight& flight, const StreamConfig& config) {
  Pipeline live(options);
  live.Start(config);
  api::ReplayFlight(flight, live, {});
  return live.Finish();
}

// StreamConfig::resident_pair_frames: a stream that keeps in memory only the
// matches of the pairs among its latest 4 frames (at each used pass) gives the
// result of one that keeps them all, bit for bit (trajectory, ortho, DTM),
// with matching-only passes (which decide reuse from the priors alone) and
// with SfM passes (which read the spilled matches back); Finish() reads the
// spilled pairs it reuses; the resident peak is below the all-in-memory one
// and the spill file is gone after Finish().
TEST(ApiStreamPairSpill, BoundedResidentPairsSameResult) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_pair_spill");
  const Flight flight = ReadFlight(flight_dir);
  Options options;
  options.seed = 3;
  auto stream = [&](const std::string& out, int window, bool pass_sfm) {
    StreamConfig config = StreamConfigFromFlight(flight_dir);
    config.output_dir = out;
    config.preview_every_frames = 0;
    config.provisional_every_frames = 6;
    config.provisional_settle_frames = 3;
    config.provisional_sfm = pass_sfm;
    config.resident_pair_frames = window;
    // Every cached pair reused (at the default 1 px most of this short
    // flight's pairs are matched again by Finish, spilled or not).
    config.match_reuse_tolerance_px = 1000;
    return StreamFlight(options, flight, config);
  };
  EXPECT_EQ(StreamConfig().resident_pair_frames, 64);
  for (const bool pass_sfm : {false, true}) {
    SCOPED_TRACE(pass_sfm ? "SfM passes" : "matching-only passes");
    const std::string tag = pass_sfm ? "sfm" : "match";
    const Result all = stream(dir + "/all_" + tag, 0, pass_sfm);
    const Result windowed = stream(dir + "/w4_" + tag, 4, pass_sfm);
    EXPECT_FALSE(std::filesystem::exists(dir + "/w4_" + tag + "/stream/pairs.spill"));
    ASSERT_EQ(all.provisional_passes.size(), 3u);  // 6, 12, 18
    ASSERT_EQ(windowed.provisional_passes.size(), 3u);
    EXPECT_EQ(all.stream_match_pairs_spilled, 0u);
    EXPECT_EQ(all.stream_match_spill_file_bytes, 0u);
    EXPECT_EQ(all.stream_match_spill_read_s, 0);
    // All in memory: the peak is the cache at Finish (nothing is dropped).
    EXPECT_EQ(all.stream_match_cache_bytes_resident_max, all.stream_match_cache_bytes);
    // Window 4 at the last used pass (18 frames): the pairs with both frames
    // before frame 14 spilled, at least those of consecutive frames.
    EXPECT_GE(windowed.stream_match_pairs_spilled, 13u);
    EXPECT_GE(windowed.stream_match_spill_file_bytes, windowed.stream_match_pairs_spilled * 144);
    EXPECT_GT(windowed.stream_match_spill_read_s, 0);
    // The peak is taken after a pass's pairs join, before the old ones
    // leave: after the last pass's (18 frames), the matches of the pairs
    // after frame 8 (those before spilled at 12 frames) plus every pair's
    // key, priors and count (168 B; on these 640x360 frames the pairs have
    // ~30 matches, ~500 B each).
    EXPECT_LT(windowed.stream_match_cache_bytes_resident_max,
              all.stream_match_cache_bytes_resident_max * 17 / 20);
    EXPECT_LE(windowed.stream_match_cache_bytes, all.stream_match_cache_bytes);  // (counted at size, not capacity)
    EXPECT_GT(windowed.stream_match_cache_bytes, all.stream_match_cache_bytes * 9 / 10);
    for (size_t k = 0; k < 3; ++k) {
      EXPECT_EQ(windowed.provisional_passes[k].pairs_matched, all.provisional_passes[k].pairs_matched);
      EXPECT_EQ(windowed.provisional_passes[k].pairs_reused, all.provisional_passes[k].pairs_reused);
      EXPECT_EQ(windowed.provisional_passes[k].registered, all.provisional_passes[k].registered);
    }
    const long reused = ReportCount(all.report_path, "pairs_reused");
    EXPECT_GT(reused, 40);
    EXPECT_EQ(ReportCount(windowed.report_path, "pairs_reused"), reused);
    EXPECT_EQ(ReportCount(windowed.report_path, "matches"), ReportCount(all.report_path, "matches"));
    EXPECT_GE(windowed.num_registered, 20u);
    for (const char* name : {"trajectory.txt", "ortho.tif", "dtm.tif"}) {
      const std::string a = ReadTextFile(dir + "/all_" + tag + "/" + name);
      EXPECT_GT(a.size(), 1000u) << name;
      EXPECT_TRUE(a == ReadTextFile(dir + "/w4_" + tag + "/" + name)) << name;
    }
    std::printf("%s: pair cache resident peak %zu B with 4 frames resident, %zu B with all; %zu pairs spilled "
                "(file %zu B), read back in %.4f s\n",
                tag.c_str(), windowed.stream_match_cache_bytes_resident_max,
                all.stream_match_cache_bytes_resident_max, windowed.stream_match_pairs_spilled,
                windowed.stream_match_spill_file_bytes, windowed.stream_match_spill_read_s);
  }

  StreamConfig bad = StreamConfigFromFlight(flight_dir);
  bad.output_dir = dir + "/bad";
  bad.resident_pair_frames = -1;
  EXPECT_THAT(bad.Check(), ::testing::HasSubstr("resident_pair_frames must be >= 0"));
}

// A pair spill file that went bad under the stream (here: cut to nothing
// once the first pairs were spilled) makes Finish() throw, naming the file;
// the file is removed all the same.
TEST(ApiStreamPairSpill, DamagedSpillFileFailsFinishNamingIt) {
  const std::string flight_dir = testing::SourceDir() + "/data_samples/road24/flight";
  const std::string dir = testing::MakeTempDir("api_stream_pair_spill_damaged");
  const Flight flight = ReadFlight(flight_dir);
  StreamConfig config = StreamConfigFromFlight(flight_dir);
  config.output_dir = dir + "/out";
  config.preview_every_frames = 0;
  config.provisional_every_frames = 6;
  config.provisional_settle_frames = 3;
  config.resident_pair_frames = 4;
  config.match_reuse_tolerance_px = 1000;  // Finish reuses (reads) every cached pair
  Options options;
  Pipeline live(options);
  live.Start(config);
  api::ReplayFlight(flight, live, {});
  const std::string spill = dir + "/out/stream/pairs.spill";
  ASSERT_TRUE(std::filesystem::exists(spill));
  // Wait (up to 60 s) for the worker to use a pass and spill its first pairs.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::filesystem::file_size(spill) == 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_GT(std::filesystem::file_size(spill), 144u);
  std::filesystem::resize_file(spill, 0);  // later appends land after a hole of zeros
  const std::string error = ErrorOf([&] { live.Finish(); });
  EXPECT_THAT(error, ::testing::HasSubstr("pair spill file " + spill));
  EXPECT_THAT(error, ::testing::HasSubstr("the record of pair (0, "));
  EXPECT_FALSE(std::filesystem::exists(spill));
  EXPECT_FALSE(live.Status().running);
}

}  // namespace
}  // namespace orthofuse
