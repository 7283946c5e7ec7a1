// Plain feature data shared by extraction, matching and SfM. No OpenCV types:
// descriptors are rows of bytes that a backend can wrap without copying.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace orthofuse {
namespace feature {

// A keypoint in the *distorted* image, pixel coordinates (x right, y down,
// origin at the centre of the top-left pixel).
struct Keypoint {
  float x = 0, y = 0;      // pixels
  float size = 0;          // diameter of the support region, pixels
  float angle_deg = -1;    // orientation, degrees in [0, 360), -1 if none
  float response = 0;      // detector score (larger = stronger)
  int octave = 0;          // pyramid level
};

enum class DescriptorKind { kFloat32, kBinary };

// Row i describes keypoint i. kFloat32: `dim` floats per row (SIFT: 128);
// kBinary: `dim` bytes per row (ORB: 32), compared by Hamming distance.
struct Descriptors {
  DescriptorKind kind = DescriptorKind::kBinary;
  int dim = 0;
  std::vector<uint8_t> data;  // rows * RowBytes(), row-major

  size_t RowBytes() const { return kind == DescriptorKind::kFloat32 ? dim * sizeof(float) : dim; }
  size_t rows() const { return RowBytes() == 0 ? 0 : data.size() / RowBytes(); }
  const float* FloatRow(size_t i) const { return reinterpret_cast<const float*>(data.data() + i * RowBytes()); }
  const uint8_t* BinaryRow(size_t i) const { return data.data() + i * RowBytes(); }
};

struct FeatureSet {
  std::vector<Keypoint> keypoints;
  Descriptors descriptors;
  size_t size() const { return keypoints.size(); }
};

}  // namespace feature
}  // namespace orthofuse
