// FeatureSpill (feature_spill.h): records of [header, keypoints, descriptor
// bytes], written with pwrite at the end of the file, read with pread.
#include "orthofuse/api/feature_spill.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>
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

std::string Errno() { return std::strerror(errno); }

}  // namespace

size_t FeatureBytes(const feature::FeatureSet& f) {
  return f.keypoints.size() * sizeof(feature::Keypoint) + f.descriptors.data.size();
}

FeatureSpill::~FeatureSpill() { Remove(); }

void FeatureSpill::Open(const std::string& path) {
  Remove();
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error("cannot create the feature spill file " + path + ": " + Errno());
  fd_ = fd;
  path_ = path;
  end_ = 0;
}

FeatureSpill::Entry FeatureSpill::Append(const feature::FeatureSet& f) {
  if (fd_ < 0) throw std::runtime_error("feature spill file: not open");
  RecordHeader h;
  h.keypoints = static_cast<uint32_t>(f.keypoints.size());
  h.kind = static_cast<uint32_t>(f.descriptors.kind);
  h.dim = f.descriptors.dim;
  h.descriptor_bytes = f.descriptors.data.size();
  if (f.keypoints.size() > UINT32_MAX)
    throw std::runtime_error("feature spill file " + path_ + ": too many keypoints");
  struct Part {
    const void* data;
    size_t bytes;
  };
  const Part parts[3] = {{&h, sizeof(h)},
                         {f.keypoints.data(), f.keypoints.size() * sizeof(feature::Keypoint)},
                         {f.descriptors.data.data(), f.descriptors.data.size()}};
  Entry e;
  e.offset = end_;
  uint64_t at = end_;
  for (const Part& part : parts) {
    const char* p = static_cast<const char*>(part.data);
    size_t left = part.bytes;
    while (left > 0) {
      const ssize_t n = ::pwrite(fd_, p, left, static_cast<off_t>(at));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        const std::string why = n < 0 ? Errno() : "nothing written";
        throw std::runtime_error("cannot write the feature spill file " + path_ + " at offset " +
                                 std::to_string(at) + ": " + why);
      }
      p += n;
      left -= static_cast<size_t>(n);
      at += static_cast<uint64_t>(n);
    }
  }
  e.bytes = at - e.offset;
  end_ = at;  // only now: a failed append leaves the next one at the same place
  return e;
}

namespace {

void ReadAt(int fd, const std::string& path, uint64_t record, void* dst, size_t bytes, uint64_t at) {
  char* p = static_cast<char*>(dst);
  while (bytes > 0) {
    const ssize_t n = ::pread(fd, p, bytes, static_cast<off_t>(at));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      throw std::runtime_error(
          "cannot read the feature spill file " + path + ": the record at offset " + std::to_string(record) +
          ": " + (n < 0 ? Errno() : "the file ends at byte " + std::to_string(at) + " (truncated?)"));
    }
    p += n;
    bytes -= static_cast<size_t>(n);
    at += static_cast<uint64_t>(n);
  }
}

}  // namespace

feature::FeatureSet FeatureSpill::Read(const Entry& e) const {
  if (fd_ < 0) throw std::runtime_error("feature spill file: not open");
  RecordHeader h;
  ReadAt(fd_, path_, e.offset, &h, sizeof(h), e.offset);
  const uint64_t expected =
      sizeof(h) + uint64_t{h.keypoints} * sizeof(feature::Keypoint) + h.descriptor_bytes;
  if (h.magic != kMagic || expected != e.bytes ||
      (h.kind != static_cast<uint32_t>(feature::DescriptorKind::kFloat32) &&
       h.kind != static_cast<uint32_t>(feature::DescriptorKind::kBinary))) {
    throw std::runtime_error("feature spill file " + path_ + ": the record at offset " +
                             std::to_string(e.offset) + " is corrupt (overwritten while the stream ran?)");
  }
  feature::FeatureSet f;
  f.keypoints.resize(h.keypoints);
  f.descriptors.kind = static_cast<feature::DescriptorKind>(h.kind);
  f.descriptors.dim = h.dim;
  f.descriptors.data.resize(h.descriptor_bytes);
  ReadAt(fd_, path_, e.offset, f.keypoints.data(), f.keypoints.size() * sizeof(feature::Keypoint),
         e.offset + sizeof(h));
  ReadAt(fd_, path_, e.offset, f.descriptors.data.data(), f.descriptors.data.size(),
         e.offset + sizeof(h) + f.keypoints.size() * sizeof(feature::Keypoint));
  return f;
}

void FeatureSpill::Remove() {
  if (fd_ < 0) return;
  ::close(fd_);
  fd_ = -1;
  ::unlink(path_.c_str());
  end_ = 0;
}

}  // namespace api
}  // namespace orthofuse
