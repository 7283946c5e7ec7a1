// Frames of uniform noise on disk for the frame decoding tests
// (frame_image_test, frame_prefetch_test): every pixel differs between frames,
// so a decode of the wrong frame or stale pixels cannot pass a comparison.
#pragma once

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace testing {

// w x h BGR noise, the same for the same seed.
inline cv::Mat NoiseImage(int w, int h, int seed) {
  cv::Mat m(h, w, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, 256);
  return m;
}

// n frames "0.EXT" .. "(n-1).EXT" in dir (frame i = NoiseImage(w, h, i)), as a
// camera sensor of that size. PNG is lossless; JPEG exercises the reduced
// (DCT-scaled) decodes.
inline CameraSensor WriteNoiseFrames(const std::string& dir, int n, int w, int h, const std::string& ext) {
  CameraSensor cam;
  cam.model.width = w;
  cam.model.height = h;
  cam.data_dir = dir;
  for (int i = 0; i < n; ++i) {
    const std::string name = std::to_string(i) + "." + ext;
    cv::imwrite(dir + "/" + name, NoiseImage(w, h, i));
    cam.frames.push_back({static_cast<int64_t>(i), name});
  }
  return cam;
}

}  // namespace testing
}  // namespace orthofuse
