#include "orthofuse/ortho/frame_prefetch.h"

#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <ctime>
#include <exception>
#include <limits>
#include <mutex>
#include <thread>
#include <unordered_map>
#include <utility>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace ortho {

namespace {

enum class Slot : uint8_t {
  kNone,      // not decoded: the thread may take it
  kDecoding,  // the thread is decoding it
  kReady,     // decoded by the thread, held until a loader call takes it
  kFailed,    // the thread's decode threw; the exception is held
  kTaken,     // handed over, or a loader call decodes it: the thread skips it
};

// One kind of frame (full or reduced): per frame its slot, the held image or
// error.
struct Frames {
  std::vector<Slot> slot;
  std::vector<FrameImage> held;
  std::vector<std::exception_ptr> error;
  size_t last_bytes = 0;  // size of the last decode: the estimate of the next one
  void Resize(size_t n) {
    slot.assign(n, Slot::kNone);
    held.assign(n, FrameImage());
    error.assign(n, nullptr);
  }
};

size_t PixelBytes(const FrameImage& f) {
  return f.empty() ? 0 : f.stride_bytes * static_cast<size_t>(f.height);
}

// Lowers the calling thread's priority by `increment` nice levels (Linux
// keeps a nice value per thread); best effort.
void LowerThreadPriority(int increment) {
#ifdef __linux__
  if (increment <= 0) return;
  const id_t tid = static_cast<id_t>(syscall(SYS_gettid));
  errno = 0;
  const int now = getpriority(PRIO_PROCESS, tid);
  if (errno != 0) return;
  setpriority(PRIO_PROCESS, tid, std::min(19, now + increment));
#else
  (void)increment;
#endif
}

double ThreadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

}  // namespace

struct FramePrefetcher::State : std::enable_shared_from_this<FramePrefetcher::State> {
  FrameSource base;
  std::vector<size_t> full_order, reduced_order;
  FramePrefetchOptions options;

  std::mutex mutex;
  std::condition_variable changed;  // a slot changed, a frame was released, or stop
  bool stop = false;
  Frames full, reduced;
  size_t full_alive = 0;   // full frames reserved or decoded by the thread and not yet dropped
  size_t bytes_alive = 0;  // their pixel bytes + those of the held reduced frames
  FramePrefetchStats stats;

  std::mutex stop_mutex;  // Stop() against itself
  std::thread thread;

  // Keeps a handed-over full frame's slot in the window until its last user
  // drops it.
  struct Lease {
    std::shared_ptr<const void> owner;  // the wrapped loader's buffer
    std::weak_ptr<State> state;
    size_t bytes = 0;
    ~Lease() {
      if (std::shared_ptr<State> s = state.lock()) s->ReleaseFull(bytes);
    }
  };

  void ReleaseFull(size_t bytes) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      --full_alive;
      bytes_alive -= bytes;
    }
    changed.notify_all();
  }

  bool Fits(bool is_full, size_t estimate) const {
    if (is_full && full_alive >= options.window) return false;
    return bytes_alive == 0 || bytes_alive + estimate <= options.max_bytes;  // one frame always fits
  }

  // The thread's decode of frame i; false when stopped.
  bool Prefetch(bool is_full, size_t i) {
    Frames& k = is_full ? full : reduced;
    std::unique_lock<std::mutex> lock(mutex);
    if (i >= k.slot.size()) return true;
    changed.wait(lock, [&] { return stop || k.slot[i] != Slot::kNone || Fits(is_full, k.last_bytes); });
    if (stop) return false;
    if (k.slot[i] != Slot::kNone) return true;  // a loader call took it meanwhile
    k.slot[i] = Slot::kDecoding;
    const size_t estimate = k.last_bytes;
    bytes_alive += estimate;
    if (is_full) ++full_alive;
    lock.unlock();

    FrameImage f;
    std::exception_ptr error;
    try {
      f = is_full ? base.load(i) : base.load_reduced(i);
    } catch (...) {
      error = std::current_exception();
    }
    const size_t bytes = PixelBytes(f);
    if (is_full && bytes > 0) {
      auto lease = std::make_shared<Lease>();
      lease->owner = std::move(f.owner);
      lease->state = weak_from_this();
      lease->bytes = bytes;
      f.owner = std::move(lease);
    }

    lock.lock();
    bytes_alive = bytes_alive - estimate + bytes;
    if (is_full && bytes == 0) --full_alive;  // no lease to release it
    if (bytes > 0) k.last_bytes = bytes;
    ++(is_full ? stats.full_decoded : stats.reduced_decoded);
    if (error) {
      k.slot[i] = Slot::kFailed;
      k.error[i] = error;
    } else {
      k.slot[i] = Slot::kReady;
      k.held[i] = std::move(f);
    }
    stats.thread_cpu_s = ThreadCpuSeconds();
    stats.full_alive_max = std::max(stats.full_alive_max, full_alive);
    stats.bytes_alive_max = std::max(stats.bytes_alive_max, bytes_alive);
    lock.unlock();
    changed.notify_all();
    return true;
  }

  void Run() {
    LowerThreadPriority(options.nice_increment);
    if (base.load_reduced) {
      for (size_t i : reduced_order) {
        if (!Prefetch(false, i)) return;
      }
    }
    for (size_t i : full_order) {
      if (!Prefetch(true, i)) return;
    }
  }

  // A loader call: the held frame, the thread's decode in progress, or a
  // decode here.
  FrameImage Load(bool is_full, size_t i) {
    Frames& k = is_full ? full : reduced;
    {
      std::unique_lock<std::mutex> lock(mutex);
      if (i < k.slot.size()) {
        bool waited = false;
        while (k.slot[i] == Slot::kDecoding) {
          waited = true;
          changed.wait(lock);
        }
        const Slot s = k.slot[i];
        k.slot[i] = Slot::kTaken;
        if (s == Slot::kReady || s == Slot::kFailed) {
          ++(is_full ? stats.full_handed : stats.reduced_handed);
          if (waited) ++(is_full ? stats.full_waited : stats.reduced_waited);
          if (s == Slot::kFailed) {
            std::exception_ptr e = std::move(k.error[i]);
            k.error[i] = nullptr;
            std::rethrow_exception(e);
          }
          FrameImage f = std::move(k.held[i]);
          k.held[i] = FrameImage();
          if (!is_full) bytes_alive -= PixelBytes(f);
          lock.unlock();
          changed.notify_all();
          return f;
        }
        ++(is_full ? stats.full_self : stats.reduced_self);
      }
    }
    return is_full ? base.load(i) : base.load_reduced(i);
  }
};

FramePrefetcher::FramePrefetcher(FrameSource source, std::vector<size_t> full_order,
                                 std::vector<size_t> reduced_order, const FramePrefetchOptions& options)
    : state_(std::make_shared<State>()) {
  if (!source.load) throw OptionsError("FramePrefetcher: the frame source has no loader");
  if (options.window == 0) throw OptionsError("FramePrefetcher: window must be >= 1");
  State& s = *state_;
  s.base = std::move(source);
  s.options = options;
  s.full.Resize(s.base.num_frames);
  s.reduced.Resize(s.base.num_frames);
  // In range, each once (the first occurrence).
  auto clean = [n = s.base.num_frames](std::vector<size_t> order) {
    std::vector<char> seen(n, 0);
    std::vector<size_t> out;
    for (size_t i : order) {
      if (i < n && !seen[i]) {
        seen[i] = 1;
        out.push_back(i);
      }
    }
    return out;
  };
  s.full_order = clean(std::move(full_order));
  s.reduced_order = clean(std::move(reduced_order));
  State* raw = state_.get();  // the thread is joined before the prefetcher lets go of the state
  s.thread = std::thread([raw] { raw->Run(); });
}

FramePrefetcher::~FramePrefetcher() { Stop(); }

FrameSource FramePrefetcher::source() const {
  FrameSource s = state_->base;
  std::shared_ptr<State> st = state_;
  s.load = [st](size_t i) { return st->Load(true, i); };
  if (state_->base.load_reduced) s.load_reduced = [st](size_t i) { return st->Load(false, i); };
  return s;
}

void FramePrefetcher::Stop() {
  State& s = *state_;
  std::lock_guard<std::mutex> stop_lock(s.stop_mutex);
  {
    std::lock_guard<std::mutex> lock(s.mutex);
    s.stop = true;
  }
  s.changed.notify_all();
  if (s.thread.joinable()) s.thread.join();
  // Frames nobody took: back to "not decoded" (a later loader call decodes
  // them), released after the lock (a full frame's lease takes it).
  std::vector<FrameImage> dropped;
  {
    std::lock_guard<std::mutex> lock(s.mutex);
    for (Frames* k : {&s.full, &s.reduced}) {
      for (size_t i = 0; i < k->slot.size(); ++i) {
        if (k->slot[i] != Slot::kReady && k->slot[i] != Slot::kFailed) continue;
        if (k == &s.reduced) s.bytes_alive -= PixelBytes(k->held[i]);
        dropped.push_back(std::move(k->held[i]));
        k->held[i] = FrameImage();
        k->error[i] = nullptr;
        k->slot[i] = Slot::kNone;
      }
    }
  }
  dropped.clear();
}

FramePrefetchStats FramePrefetcher::stats() const {
  std::lock_guard<std::mutex> lock(state_->mutex);
  return state_->stats;
}

FrameSource WithDecodedFrames(FrameSource source, std::shared_ptr<DecodedFrames> decoded) {
  if (!decoded) return source;
  // Takes frame i out of `map` (under decoded->mu), or returns an empty image.
  auto take = [](DecodedFrames& d, std::unordered_map<size_t, FrameImage>& map, size_t* taken, size_t i) {
    std::lock_guard<std::mutex> lock(d.mu);
    const auto it = map.find(i);
    if (it == map.end()) return FrameImage();
    FrameImage f = std::move(it->second);
    map.erase(it);
    ++*taken;
    return f;
  };
  if (source.load) {
    source.load = [decoded, take, load = std::move(source.load)](size_t i) {
      FrameImage f = take(*decoded, decoded->full, &decoded->full_taken, i);
      return f.empty() ? load(i) : f;
    };
  }
  if (source.load_reduced) {
    source.load_reduced = [decoded, take, load = std::move(source.load_reduced)](size_t i) {
      FrameImage f = take(*decoded, decoded->reduced, &decoded->reduced_taken, i);
      return f.empty() ? load(i) : f;
    };
  }
  return source;
}

std::vector<size_t> NorthFirstFrameOrder(const CameraModel& camera,
                                         const std::vector<Rigid3d>& world_from_cam,
                                         const std::function<double(double x_m, double y_m)>& ground_height,
                                         double fallback_height_m) {
  const double w = camera.width, h = camera.height;
  const Eigen::Vector2d corners[4] = {{-0.5, -0.5}, {w - 0.5, -0.5}, {-0.5, h - 0.5}, {w - 0.5, h - 0.5}};
  Eigen::Vector3d rays[4];
  for (int c = 0; c < 4; ++c) rays[c] = camera.Unproject(corners[c]);
  std::vector<std::pair<double, size_t>> north;  // (northmost corner y, frame)
  for (size_t i = 0; i < world_from_cam.size(); ++i) {
    const Rigid3d& pose = world_from_cam[i];
    const Eigen::Vector3d& centre = pose.translation;
    if (!centre.allFinite() || !pose.rotation.coeffs().allFinite()) continue;
    double z = ground_height ? ground_height(centre.x(), centre.y()) : fallback_height_m;
    if (!std::isfinite(z)) z = fallback_height_m;
    if (!std::isfinite(z)) continue;
    double y_max = -std::numeric_limits<double>::infinity();
    for (const Eigen::Vector3d& ray : rays) {
      const Eigen::Vector3d d = pose.rotation * ray;
      if (!(d.z() < 0) || !(centre.z() > z)) continue;  // not looking down at the ground
      y_max = std::max(y_max, centre.y() + (z - centre.z()) / d.z() * d.y());
    }
    if (std::isfinite(y_max)) north.emplace_back(y_max, i);
  }
  std::stable_sort(north.begin(), north.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<size_t> order;
  order.reserve(north.size());
  for (const auto& p : north) order.push_back(p.second);
  return order;
}

}  // namespace ortho
}  // namespace orthofuse
