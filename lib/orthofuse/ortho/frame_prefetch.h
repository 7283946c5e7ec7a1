// Frames decoded ahead of the ortho stage on a background thread, so that
// their decoding (a quarter of the ortho's CPU on 1080p JPEG frames) runs
// while an earlier stage leaves a core idle (the SfM: Ceres on one thread)
// instead of on the ortho's critical path.
//
// A FramePrefetcher wraps a FrameSource: its thread decodes the reduced
// frames of `reduced_order` (the illumination solve's, 1/64 of a frame each)
// and then the full frames of `full_order`, each at most once, into a
// bounded window; source() is a FrameSource whose loaders hand a prefetched
// frame over (its buffer, no copy), wait for it when the thread is decoding
// it, and else decode it themselves as the wrapped source does (the thread
// then skips it). The pixels are the wrapped loaders' own, so the ortho's
// output does not depend on what was prefetched. A decode error of the
// thread is rethrown by the loader call that asks for that frame (the
// wrapped source's exception, e.g. InputError naming the file), as if the
// caller had decoded it; frames nobody asks for report nothing.
//
// Memory: at most options.window full frames decoded by the thread are alive
// at once, counting those handed over and still in use (the ortho's frame
// cache holds a band's frames), and at most options.max_bytes of pixels
// (full frames alive as above + reduced frames not yet handed over; one
// frame over at most). So the thread runs at most a window ahead of the
// ortho and never decodes a frame that it would have to drop.
//
//   ortho::FramePrefetcher prefetch(ortho::FramesFromFlight(cam), NorthFirstFrameOrder(...), all, {});
//   ... the SfM runs meanwhile ...
//   ortho::BuildOrthophoto(prefetch.source(), ...);
//   // ~FramePrefetcher stops the thread (after the decode in progress) and joins it.
#pragma once

#include <cstddef>
#include <functional>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <vector>

#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/ortho/frame_image.h"
#include "orthofuse/sensor/camera.h"

namespace orthofuse {
namespace ortho {

struct FramePrefetchOptions {
  size_t window = 48;                    // most prefetched full frames alive at once (>= 1)
  size_t max_bytes = size_t{512} << 20;  // most prefetched pixel bytes alive at once
  // The thread's niceness above its creator's (Linux: per thread); 0 = the
  // creator's priority. Raising it barely spares the stage it overlaps but
  // starves the thread on a loaded machine (road84, load ~9, medians of 6,
  // the SfM on two threads: SfM 1.18 s without a prefetch, 1.42 s with +10,
  // 1.57 s with 0; full frames prefetched 23 / 84 with +10, 84 / 84 with 0;
  // ortho 3.50, 3.29, 2.53 s; docs/pipeline.md, "Frame prefetch").
  int nice_increment = 0;
};

struct FramePrefetchStats {
  size_t full_decoded = 0, reduced_decoded = 0;  // decoded by the thread (errors included)
  size_t full_handed = 0, reduced_handed = 0;    // of those, handed to a loader call
  size_t full_waited = 0, reduced_waited = 0;    // loader calls that waited for the thread's decode
  size_t full_self = 0, reduced_self = 0;        // loader calls that decoded the frame themselves
  size_t full_alive_max = 0;                     // most prefetched full frames alive at once
  size_t bytes_alive_max = 0;                    // most prefetched pixel bytes alive at once
  double thread_cpu_s = 0;                       // CPU time of the prefetch thread so far
};

class FramePrefetcher {
 public:
  // Starts the thread. Frame indices outside [0, source.num_frames) and
  // repeats are ignored; reduced_order is ignored when the source has no
  // load_reduced. Throws OptionsError when the source has no loader or
  // options.window is 0.
  FramePrefetcher(FrameSource source, std::vector<size_t> full_order, std::vector<size_t> reduced_order,
                  const FramePrefetchOptions& options = {});
  ~FramePrefetcher();  // Stop()
  FramePrefetcher(const FramePrefetcher&) = delete;
  FramePrefetcher& operator=(const FramePrefetcher&) = delete;

  // The wrapped source with the prefetching loaders (thread-safe, as the
  // wrapped ones). Stays usable after Stop() and after the prefetcher is
  // gone: the loaders then decode every frame not already handed over.
  FrameSource source() const;
  // Stops the thread after the decode in progress (no new decode), joins it,
  // and drops the frames it holds that nobody took. Idempotent.
  void Stop();
  FramePrefetchStats stats() const;

 private:
  struct State;
  std::shared_ptr<State> state_;
};

// Frames decoded before the ortho stage was reached (the streaming API
// decodes the latest frames as they arrive, while the cores are idle
// between frames), for WithDecodedFrames to hand over instead of decoding
// them again. Filled by the producer under `mu`; full and reduced by frame
// index (FrameSource::load / load_reduced).
struct DecodedFrames {
  std::mutex mu;
  std::unordered_map<size_t, FrameImage> full, reduced;
  size_t full_taken = 0, reduced_taken = 0;  // handed over by WithDecodedFrames' loaders
};

// `source` whose loaders take frame i from `decoded` when it holds it (once:
// the entry is removed, so the frame's memory then lives as long as the
// caller's use of it) and else call the wrapped loaders. The frames in
// `decoded` must be the wrapped loaders' own pixels (decoded by them), so
// that the output does not depend on what was decoded ahead. `decoded` null:
// `source` unchanged.
FrameSource WithDecodedFrames(FrameSource source, std::shared_ptr<DecodedFrames> decoded);

// Frames in the order an ortho rendered north to south first needs them:
// by the northmost ground point of the frame's four image corners (rays from
// world_from_cam[i] intersected with the horizontal plane at
// ground_height(x, y) under the camera, or at fallback_height_m where that
// is not finite), northmost first, ties by index. Frames with a non-finite
// pose or no corner looking down are left out.
std::vector<size_t> NorthFirstFrameOrder(const CameraModel& camera,
                                         const std::vector<Rigid3d>& world_from_cam,
                                         const std::function<double(double x_m, double y_m)>& ground_height,
                                         double fallback_height_m);

}  // namespace ortho
}  // namespace orthofuse
