// FeatureSpill (feature_spill.h): records of [header, keypoints, descriptor
// bytes] in an AppendFile.
#include "orthofuse/api/feature_spill.h"

#include <stdexcept>
#include <string>
#include <type_traits>

namespace orthofuse {
namespace api {

namespace {

static_assert(std::is_trivially_copyable<feature::Keypoint>::value, "keypoints are stored raw");
static_assert(sizeof(feature::Keypoint) == 24, "the spill record layout assumes 24-byte keypoints");

constexpr uint32_t kMagic = 0x5053464f;  // "OFSP"

struct RecordHeader {
  uint32_t magic = kMagic;
  uint32_t keypoints = 0;
  uint32_t kind = 0;  // feature::DescriptorKind
  int32_t dim = 0;
  uint64_t descriptor_bytes = 0;
};
static_assert(sizeof(RecordHeader) == 24, "no padding in the record header");

}  // namespace

size_t FeatureBytes(const feature::FeatureSet& f) {
  return f.keypoints.size() * sizeof(feature::Keypoint) + f.descriptors.data.size();
}

FeatureSpill::Entry FeatureSpill::Append(const feature::FeatureSet& f) {
  RecordHeader h;
  h.keypoints = static_cast<uint32_t>(f.keypoints.size());
  h.kind = static_cast<uint32_t>(f.descriptors.kind);
  h.dim = f.descriptors.dim;
  h.descriptor_bytes = f.descriptors.data.size();
  if (f.keypoints.size() > UINT32_MAX)
    throw std::runtime_error("feature spill file " + file_.path() + ": too many keypoints");
  Entry e;
  e.offset = file_.Append({{&h, sizeof(h)},
                           {f.keypoints.data(), f.keypoints.size() * sizeof(feature::Keypoint)},
                           {f.descriptors.data.data(), f.descriptors.data.size()}});
  e.bytes = file_.size() - e.offset;
  return e;
}

feature::FeatureSet FeatureSpill::Read(const Entry& e) const {
  const std::string where = "the record at offset " + std::to_string(e.offset);
  RecordHeader h;
  file_.Read(e.offset, &h, sizeof(h), where);
  const uint64_t expected =
      sizeof(h) + uint64_t{h.keypoints} * sizeof(feature::Keypoint) + h.descriptor_bytes;
  if (h.magic != kMagic || expected != e.bytes ||
      (h.kind != static_cast<uint32_t>(feature::DescriptorKind::kFloat32) &&
       h.kind != static_cast<uint32_t>(feature::DescriptorKind::kBinary))) {
    throw std::runtime_error("feature spill file " + file_.path() + ": the record at offset " +
                             std::to_string(e.offset) + " is corrupt (overwritten while the stream ran?)");
  }
  feature::FeatureSet f;
  f.keypoints.resize(h.keypoints);
  f.descriptors.kind = static_cast<feature::DescriptorKind>(h.kind);
  f.descriptors.dim = h.dim;
  f.descriptors.data.resize(h.descriptor_bytes);
  file_.Read(e.offset + sizeof(h), f.keypoints.data(), f.keypoints.size() * sizeof(feature::Keypoint), where);
  file_.Read(e.offset + sizeof(h) + f.keypoints.size() * sizeof(feature::Keypoint), f.descriptors.data.data(),
             f.descriptors.data.size(), where);
  return f;
}

}  // namespace api
}  // namespace orthofuse
