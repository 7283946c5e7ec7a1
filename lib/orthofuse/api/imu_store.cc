// ImuStore: resident samples in a deque, older ones appended to an
// AppendFile a block at a time, each block checked against its CRC-32 when
// it is read back.
#include "orthofuse/api/imu_store.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace api {
namespace {

void Encode(const ImuSample& s, uint8_t* out) {
  const double v[6] = {s.gyro_radps.x(), s.gyro_radps.y(), s.gyro_radps.z(),
                       s.accel_mps2.x(), s.accel_mps2.y(), s.accel_mps2.z()};
  std::memcpy(out, &s.t_ns, 8);
  std::memcpy(out + 8, v, 48);
}

ImuSample Decode(const uint8_t* in) {
  ImuSample s;
  double v[6];
  std::memcpy(&s.t_ns, in, 8);
  std::memcpy(v, in + 8, 48);
  s.gyro_radps = Eigen::Vector3d(v[0], v[1], v[2]);
  s.accel_mps2 = Eigen::Vector3d(v[3], v[4], v[5]);
  return s;
}

}  // namespace

ImuStore::~ImuStore() { Remove(); }

void ImuStore::Open(const std::string& spill_path, double resident_s) {
  Remove();
  std::lock_guard<std::mutex> lock(mu_);
  window_ns_ = static_cast<int64_t>(resident_s * 1e9);
  if (window_ns_ > 0) file_.Open(spill_path);
}

void ImuStore::Append(const ImuSample& sample) {
  std::lock_guard<std::mutex> lock(mu_);
  resident_.push_back(sample);
  ++size_;
  resident_max_ = std::max(resident_max_, resident_.size());
  // Whole blocks whose last sample is older than the window.
  while (window_ns_ > 0 && !spill_failed_ && resident_.size() > kBlockSamples &&
         sample.t_ns - resident_[kBlockSamples - 1].t_ns > window_ns_) {
    if (!SpillOldestBlock()) break;
  }
}

bool ImuStore::SpillOldestBlock() {
  std::vector<uint8_t> bytes(kBlockSamples * kSampleBytes);
  for (size_t i = 0; i < kBlockSamples; ++i) Encode(resident_[i], bytes.data() + i * kSampleBytes);
  Block b;
  try {
    b.offset = file_.Append({{bytes.data(), bytes.size()}});
  } catch (const std::exception& e) {
    spill_failed_ = true;
    spill_error_ = std::string(e.what()) + " (the later IMU samples stayed in memory)";
    return false;
  }
  b.samples = static_cast<uint32_t>(kBlockSamples);
  b.crc = Crc32(bytes.data(), bytes.size());
  b.first_t_ns = resident_.front().t_ns;
  b.last_t_ns = resident_[kBlockSamples - 1].t_ns;
  blocks_.push_back(b);
  spilled_ += kBlockSamples;
  resident_.erase(resident_.begin(), resident_.begin() + kBlockSamples);
  return true;
}

std::vector<ImuSample> ImuStore::Range(int64_t from_ns, int64_t to_ns) const {
  std::vector<Block> blocks;
  std::vector<ImuSample> out;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (const Block& b : blocks_) {
      if (b.last_t_ns >= from_ns && b.first_t_ns <= to_ns) blocks.push_back(b);
    }
    size_t n = 0;
    for (const ImuSample& s : resident_) n += s.t_ns >= from_ns && s.t_ns <= to_ns;
    out.reserve(n + blocks.size() * kBlockSamples);
    // (The file is read below, outside the lock; the resident part is appended after.)
    if (blocks.empty()) {
      for (const ImuSample& s : resident_) {
        if (s.t_ns >= from_ns && s.t_ns <= to_ns) out.push_back(s);
      }
      return out;
    }
  }
  const Timer timer;
  std::vector<uint8_t> bytes;
  for (const Block& b : blocks) {
    AppendBlock(b, from_ns, to_ns, std::numeric_limits<int64_t>::min(), &bytes, &out);
  }
  std::lock_guard<std::mutex> lock(mu_);
  read_s_ += timer.ElapsedSeconds();
  // Resident samples after the blocks read (more blocks may have been spilled
  // meanwhile: take what follows the last sample read, from the file or here).
  const int64_t after = out.empty() ? std::numeric_limits<int64_t>::min() : out.back().t_ns;
  for (const Block& b : blocks_) {
    if (b.first_t_ns > blocks.back().last_t_ns && b.first_t_ns <= to_ns) {
      AppendBlock(b, from_ns, to_ns, after, &bytes, &out);  // spilled while we read: rare; under the lock
    }
  }
  for (const ImuSample& s : resident_) {
    if (s.t_ns > after && s.t_ns >= from_ns && s.t_ns <= to_ns) out.push_back(s);
  }
  return out;
}

void ImuStore::AppendBlock(const Block& b, int64_t from_ns, int64_t to_ns, int64_t after_ns,
                           std::vector<uint8_t>* bytes, std::vector<ImuSample>* out) const {
  bytes->resize(size_t{b.samples} * kSampleBytes);
  file_.Read(b.offset, bytes->data(), bytes->size(), "block at offset " + std::to_string(b.offset));
  if (Crc32(bytes->data(), bytes->size()) != b.crc) {
    throw std::runtime_error("IMU spill file " + file_.path() + ": the block at offset " + std::to_string(b.offset) +
                             " is corrupt (overwritten while the stream ran?)");
  }
  for (size_t i = 0; i < b.samples; ++i) {
    const ImuSample s = Decode(bytes->data() + i * kSampleBytes);
    if (s.t_ns > after_ns && s.t_ns >= from_ns && s.t_ns <= to_ns) out->push_back(s);
  }
}

size_t ImuStore::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return size_;
}
int64_t ImuStore::last_t_ns() const {
  std::lock_guard<std::mutex> lock(mu_);
  if (!resident_.empty()) return resident_.back().t_ns;
  return blocks_.empty() ? std::numeric_limits<int64_t>::min() : blocks_.back().last_t_ns;
}
size_t ImuStore::resident() const {
  std::lock_guard<std::mutex> lock(mu_);
  return resident_.size();
}
size_t ImuStore::resident_max() const {
  std::lock_guard<std::mutex> lock(mu_);
  return resident_max_;
}
size_t ImuStore::spilled() const {
  std::lock_guard<std::mutex> lock(mu_);
  return spilled_;
}
double ImuStore::read_s() const {
  std::lock_guard<std::mutex> lock(mu_);
  return read_s_;
}
std::string ImuStore::spill_error() const {
  std::lock_guard<std::mutex> lock(mu_);
  return spill_error_;
}

void ImuStore::Remove() {
  std::lock_guard<std::mutex> lock(mu_);
  file_.Remove();
  blocks_.clear();
  resident_.clear();
  size_ = spilled_ = resident_max_ = 0;
  read_s_ = 0;
  spill_failed_ = false;
  spill_error_.clear();
  window_ns_ = 0;
}

}  // namespace api
}  // namespace orthofuse
