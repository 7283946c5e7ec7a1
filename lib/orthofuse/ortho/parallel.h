// Internal to the ortho module: an OpenMP loop that does not terminate the
// process when an iteration throws (an exception must not leave an OpenMP
// region). The first exception is kept, the remaining iterations are
// skipped, and it is rethrown on the calling thread after the loop.
#pragma once

#include <omp.h>

#include <atomic>
#include <exception>
#include <mutex>

namespace orthofuse {
namespace ortho {
namespace internal {

// Calls body(i) for i in [0, n) on `threads` threads (0 = all), dynamic
// schedule with the given chunk.
template <typename Body>
void ParallelFor(long n, int threads, int chunk, Body&& body) {
  std::exception_ptr error;
  std::mutex mutex;
  std::atomic<bool> failed{false};
  const int t = threads > 0 ? threads : omp_get_max_threads();
#pragma omp parallel for schedule(dynamic, chunk) num_threads(t)
  for (long i = 0; i < n; ++i) {
    if (failed.load(std::memory_order_relaxed)) continue;
    try {
      body(i);
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex);
      if (!error) error = std::current_exception();
      failed = true;
    }
  }
  if (error) std::rethrow_exception(error);
}

}  // namespace internal
}  // namespace ortho
}  // namespace orthofuse
