// Camera frames as the ortho stage consumes them: plain 8-bit images behind
// a loader function, so the pipeline can stream frames from disk and tests
// can render them in memory, and at most a bounded window of decoded frames
// is alive at a time (orthophoto.h keeps an LRU cache of them).
//
//   ortho::FrameSource frames = ortho::FramesFromFlight(flight.cam);  // JPEG/PNG files
//   ortho::FrameSource frames;                                         // or any loader
//   frames.num_frames = n;
//   frames.load = [&](size_t i) { return ortho::FrameImageFromMat(sim::RenderFrame(s, i)); };
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "orthofuse/sensor/flight.h"

namespace orthofuse {
namespace ortho {

// A read-only 8-bit image: `channels` interleaved samples per pixel (3 = BGR,
// the OpenCV order; 1 = grey), rows `stride_bytes` apart. `owner` keeps the
// pixels alive (a decoded cv::Mat, a std::vector, ...), so wrapping an
// existing buffer costs no copy.
struct FrameImage {
  int width = 0;
  int height = 0;
  int channels = 0;
  size_t stride_bytes = 0;
  const uint8_t* data = nullptr;
  std::shared_ptr<const void> owner;

  bool empty() const { return data == nullptr || width <= 0 || height <= 0; }
  const uint8_t* Row(int y) const { return data + static_cast<size_t>(y) * stride_bytes; }
  // A deep copy into owned storage (tightly packed rows).
  static FrameImage Copy(int width, int height, int channels, const uint8_t* pixels, size_t stride_bytes);
};

// How the ortho stage gets frame i (0 <= i < num_frames, the order of the
// poses). Loaders may be called from several threads at once.
struct FrameSource {
  size_t num_frames = 0;
  // Full-resolution frame, BGR or grey, the camera model's size. Throws (any
  // std::exception, e.g. InputError naming the file) if the frame cannot be
  // read.
  std::function<FrameImage(size_t frame)> load;
  // Optional: a reduced copy (any size about 1/4 .. 1/16 of the frame, same
  // aspect) for the illumination solve, e.g. a DCT-domain reduced JPEG
  // decode, much cheaper than `load`. When empty, `load` is used and the
  // frame is reduced in memory.
  std::function<FrameImage(size_t frame)> load_reduced;
  // Optional camera mask (1 channel, the camera model's size; 0 = pixel not
  // usable, e.g. landing gear in view). Empty: every pixel is usable.
  FrameImage mask;
};

// Frames of a flight's camera from disk (cam.FramePath(i)), decoded with
// OpenCV; `load_reduced` decodes JPEGs at 1/8 scale in the DCT domain. The
// mask (cam.mask_path) is read now. Throws InputError naming the file when
// the mask is unreadable; frame errors are thrown by the loaders.
FrameSource FramesFromFlight(const CameraSensor& cam);

}  // namespace ortho
}  // namespace orthofuse
