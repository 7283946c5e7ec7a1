// PairSpill (pair_spill.h): records of [header, raw matches] with a CRC-32,
// written with pwrite at the end of the file, read with pread.
#include "orthofuse/api/pair_spill.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <type_traits>
#include <vector>

namespace orthofuse {
namespace api {

namespace {

static_assert(std::is_trivially_copyable<matching::FeatureMatch>::value, "matches are stored raw");
static_assert(sizeof(matching::FeatureMatch) == 12, "the spill record layout assumes 12-byte matches");

constexpr uint32_t kMagic = 0x5350464f;  // "OFPS"

struct RecordHeader {
  uint32_t magic = kMagic;
  uint32_t frame_a = 0, frame_b = 0;
  uint32_t num_matches = 0;
  uint32_t num_candidates = 0, num_putative = 0;
  uint32_t verified = 0;
  uint32_t crc = 0;  // of the header (with crc = 0) and the matches
  double rotation[9] = {};  // b_from_a_rotation, column-major (Eigen's storage)
  double direction[3] = {};
  double match_seconds = 0, verify_seconds = 0;
};
static_assert(sizeof(RecordHeader) == 144, "no padding in the record header");

std::string Errno() { return std::strerror(errno); }

const std::array<uint32_t, 256>& CrcTable() {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  return table;
}

uint32_t RecordCrc(RecordHeader h, const void* matches, size_t bytes) {
  h.crc = 0;
  return Crc32(matches, bytes, Crc32(&h, sizeof(h)));
}

}  // namespace

uint32_t Crc32(const void* data, size_t bytes, uint32_t crc) {
  const std::array<uint32_t, 256>& t = CrcTable();
  const unsigned char* p = static_cast<const unsigned char*>(data);
  uint32_t c = ~crc;
  for (size_t i = 0; i < bytes; ++i) c = t[(c ^ p[i]) & 0xffu] ^ (c >> 8);
  return ~c;
}

PairSpill::~PairSpill() { Remove(); }

void PairSpill::Open(const std::string& path) {
  Remove();
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error("cannot create the pair spill file " + path + ": " + Errno());
  fd_ = fd;
  path_ = path;
  end_ = 0;
}

PairSpill::Entry PairSpill::Append(const matching::PairMatches& m) {
  if (fd_ < 0) throw std::runtime_error("pair spill file: not open");
  if (m.matches.size() > UINT32_MAX) throw std::runtime_error("pair spill file " + path_ + ": too many matches");
  RecordHeader h;
  h.frame_a = m.frame_a;
  h.frame_b = m.frame_b;
  h.num_matches = static_cast<uint32_t>(m.matches.size());
  h.num_candidates = m.num_candidates;
  h.num_putative = m.num_putative;
  h.verified = m.verified ? 1 : 0;
  std::memcpy(h.rotation, m.b_from_a_rotation.data(), sizeof(h.rotation));
  std::memcpy(h.direction, m.b_from_a_direction.data(), sizeof(h.direction));
  h.match_seconds = m.match_seconds;
  h.verify_seconds = m.verify_seconds;
  const size_t match_bytes = m.matches.size() * sizeof(matching::FeatureMatch);
  h.crc = RecordCrc(h, m.matches.data(), match_bytes);
  // One write of the whole record.
  std::vector<char> record(sizeof(h) + match_bytes);
  std::memcpy(record.data(), &h, sizeof(h));
  if (match_bytes > 0) std::memcpy(record.data() + sizeof(h), m.matches.data(), match_bytes);
  Entry e;
  e.offset = end_;
  uint64_t at = end_;
  const char* p = record.data();
  size_t left = record.size();
  while (left > 0) {
    const ssize_t n = ::pwrite(fd_, p, left, static_cast<off_t>(at));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = n < 0 ? Errno() : "nothing written";
      throw std::runtime_error("cannot write the pair spill file " + path_ + " at offset " + std::to_string(at) +
                               ": " + why);
    }
    p += n;
    left -= static_cast<size_t>(n);
    at += static_cast<uint64_t>(n);
  }
  e.bytes = at - e.offset;
  end_ = at;  // only now: a failed append leaves the next one at the same place
  return e;
}

matching::PairMatches PairSpill::Read(uint32_t a, uint32_t b, const Entry& e) const {
  if (fd_ < 0) throw std::runtime_error("pair spill file: not open");
  const std::string where = "the record of pair (" + std::to_string(a) + ", " + std::to_string(b) +
                            ") at offset " + std::to_string(e.offset);
  if (e.bytes < sizeof(RecordHeader)) {
    throw std::runtime_error("pair spill file " + path_ + ": " + where + ": bad record size " +
                             std::to_string(e.bytes));
  }
  std::vector<char> record(e.bytes);
  {
    char* p = record.data();
    size_t left = record.size();
    uint64_t at = e.offset;
    while (left > 0) {
      const ssize_t n = ::pread(fd_, p, left, static_cast<off_t>(at));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        throw std::runtime_error("cannot read the pair spill file " + path_ + ": " + where + ": " +
                                 (n < 0 ? Errno() : "the file ends at byte " + std::to_string(at) + " (truncated?)"));
      }
      p += n;
      left -= static_cast<size_t>(n);
      at += static_cast<uint64_t>(n);
    }
  }
  RecordHeader h;
  std::memcpy(&h, record.data(), sizeof(h));
  const size_t match_bytes = record.size() - sizeof(h);
  const char* problem = nullptr;
  if (h.magic != kMagic) {
    problem = "no record header there";
  } else if (h.frame_a != a || h.frame_b != b) {
    problem = "it holds another pair";
  } else if (uint64_t{h.num_matches} * sizeof(matching::FeatureMatch) != match_bytes) {
    problem = "its length does not match";
  } else if (RecordCrc(h, record.data() + sizeof(h), match_bytes) != h.crc) {
    problem = "CRC mismatch";
  }
  if (problem) {
    throw std::runtime_error("pair spill file " + path_ + ": " + where + " is corrupt (" + problem +
                             "; overwritten while the stream ran?)");
  }
  matching::PairMatches m;
  m.frame_a = h.frame_a;
  m.frame_b = h.frame_b;
  m.matches.resize(h.num_matches);
  if (match_bytes > 0) std::memcpy(m.matches.data(), record.data() + sizeof(h), match_bytes);
  m.num_candidates = h.num_candidates;
  m.num_putative = h.num_putative;
  m.verified = h.verified != 0;
  std::memcpy(m.b_from_a_rotation.data(), h.rotation, sizeof(h.rotation));
  std::memcpy(m.b_from_a_direction.data(), h.direction, sizeof(h.direction));
  m.match_seconds = h.match_seconds;
  m.verify_seconds = h.verify_seconds;
  return m;
}

void PairSpill::Remove() {
  if (fd_ < 0) return;
  ::close(fd_);
  fd_ = -1;
  ::unlink(path_.c_str());
  end_ = 0;
}

}  // namespace api
}  // namespace orthofuse
