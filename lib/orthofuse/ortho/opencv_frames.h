// OpenCV adapters for frame_image.h, kept out of the core headers so that
// embedders of the ortho API need no OpenCV headers.
#pragma once

#include <memory>
#include <opencv2/core.hpp>

#include "orthofuse/ortho/frame_image.h"

namespace orthofuse {
namespace ortho {

// Wraps an 8-bit 1- or 3-channel cv::Mat without copying (the FrameImage
// shares the Mat's buffer). An empty or non-8-bit Mat gives an empty image.
inline FrameImage FrameImageFromMat(const cv::Mat& mat) {
  FrameImage f;
  if (mat.empty() || mat.depth() != CV_8U || (mat.channels() != 1 && mat.channels() != 3)) return f;
  auto owner = std::make_shared<cv::Mat>(mat);  // shares the pixels (reference counted)
  f.width = mat.cols;
  f.height = mat.rows;
  f.channels = mat.channels();
  f.stride_bytes = mat.step[0];
  f.data = owner->ptr<uint8_t>(0);
  f.owner = owner;
  return f;
}

// A cv::Mat header over a FrameImage's pixels (no copy; valid while the
// FrameImage's owner lives).
inline cv::Mat MatView(const FrameImage& f) {
  if (f.empty()) return cv::Mat();
  return cv::Mat(f.height, f.width, CV_8UC(f.channels), const_cast<uint8_t*>(f.data), f.stride_bytes);
}

}  // namespace ortho
}  // namespace orthofuse
