// PairSpill (pair_spill.h): records of [header, raw matches] with a CRC-32
// in an AppendFile.
#include "orthofuse/api/pair_spill.h"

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

uint32_t RecordCrc(RecordHeader h, const void* matches, size_t bytes) {
  h.crc = 0;
  return Crc32(matches, bytes, Crc32(&h, sizeof(h)));
}

}  // namespace

PairSpill::Entry PairSpill::Append(const matching::PairMatches& m) {
  if (m.matches.size() > UINT32_MAX)
    throw std::runtime_error("pair spill file " + file_.path() + ": too many matches");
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
  Entry e;
  e.offset = file_.Append({{&h, sizeof(h)}, {m.matches.data(), match_bytes}});
  e.bytes = file_.size() - e.offset;
  return e;
}

matching::PairMatches PairSpill::Read(uint32_t a, uint32_t b, const Entry& e) const {
  const std::string where = "the record of pair (" + std::to_string(a) + ", " + std::to_string(b) +
                            ") at offset " + std::to_string(e.offset);
  if (e.bytes < sizeof(RecordHeader)) {
    throw std::runtime_error("pair spill file " + file_.path() + ": " + where + ": bad record size " +
                             std::to_string(e.bytes));
  }
  std::vector<char> record(e.bytes);
  file_.Read(e.offset, record.data(), record.size(), where);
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
    throw std::runtime_error("pair spill file " + file_.path() + ": " + where + " is corrupt (" + problem +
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

}  // namespace api
}  // namespace orthofuse
