// The streaming API's IMU samples (StreamConfig::resident_imu_seconds): the
// latest samples in memory, older ones in one append-only spill file in the
// stream's work folder (imu.spill), in blocks of kBlockSamples with a CRC-32
// each, read back by Finish() (all, once) and by any reader of a time range
// that reaches before the resident ones (the provisional passes and the
// preview fuse a window: fusion/windowed_fusion.h, so they normally read
// resident samples only). ~12 kB per second of flight at 200 Hz (56 B per
// sample); with the store a stream holds a window of them, not the flight.
//
// Samples are stored raw: what is read back is what was pushed, bit for bit
// (a stream that spills gives the same Finish() as one that does not). A
// damaged or truncated file is an error naming it, never different samples.
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <limits>
#include <mutex>
#include <string>
#include <vector>

#include "orthofuse/sensor/flight.h"
#include "orthofuse/util/append_file.h"

namespace orthofuse {
namespace api {

class ImuStore {
 public:
  ImuStore() = default;
  ~ImuStore();  // Remove()
  ImuStore(const ImuStore&) = delete;
  ImuStore& operator=(const ImuStore&) = delete;

  // Starts empty. resident_s > 0: samples older than resident_s before the
  // latest one go to `spill_path` (created, truncated; throws
  // std::runtime_error naming it) a block at a time; 0: all in memory.
  void Open(const std::string& spill_path, double resident_s);

  // Appends a sample (increasing time, checked by the caller; one writer),
  // then spills the blocks beyond the window. An I/O error while spilling
  // stops the spilling (the samples stay in memory, the result is the same)
  // and is kept for spill_error().
  void Append(const ImuSample& sample);

  // The samples with from_ns <= t_ns <= to_ns, in order, the spilled ones
  // read back. Any thread. Throws std::runtime_error naming the file on an
  // I/O error or a block that fails its check.
  std::vector<ImuSample> Range(int64_t from_ns = std::numeric_limits<int64_t>::min(),
                               int64_t to_ns = std::numeric_limits<int64_t>::max()) const;

  size_t size() const;  // samples appended so far
  bool empty() const { return size() == 0; }
  int64_t last_t_ns() const;        // of the latest sample (min() when empty)
  size_t resident() const;          // samples in memory
  size_t resident_max() const;      // its peak
  size_t spilled() const;           // samples in the file
  double read_s() const;            // time spent reading the file back so far
  std::string spill_error() const;  // why spilling stopped ("" = it did not)

  // Closes and deletes the file (no other thread may use the store); keeps
  // nothing. No-op when not open.
  void Remove();

  static constexpr size_t kBlockSamples = 200;  // 1 s at 200 Hz, 11.2 kB
  static constexpr size_t kSampleBytes = 56;    // t_ns, gyro xyz, accel xyz (8 B each)

 private:
  struct Block {
    uint64_t offset = 0;
    uint32_t samples = 0;
    uint32_t crc = 0;
    int64_t first_t_ns = 0, last_t_ns = 0;
  };
  bool SpillOldestBlock();  // under mu_
  // Reads block b back (bytes: scratch), checks its CRC, and appends its
  // samples with from_ns <= t_ns <= to_ns and t_ns > after_ns to *out.
  void AppendBlock(const Block& b, int64_t from_ns, int64_t to_ns, int64_t after_ns, std::vector<uint8_t>* bytes,
                   std::vector<ImuSample>* out) const;

  mutable std::mutex mu_;
  AppendFile file_{"IMU spill file"};
  int64_t window_ns_ = 0;
  std::vector<Block> blocks_;       // the spilled samples, oldest first
  std::deque<ImuSample> resident_;  // the samples after them
  size_t size_ = 0, spilled_ = 0, resident_max_ = 0;
  mutable double read_s_ = 0;
  bool spill_failed_ = false;
  std::string spill_error_;
};

}  // namespace api
}  // namespace orthofuse
