// Internal to the ortho module: a thread-safe LRU cache of decoded,
// pre-processed frames, so the tiles in flight find their frames without
// decoding them again and at most about `capacity` frames are alive.
#pragma once

#include <cstddef>
#include <functional>
#include <future>
#include <list>
#include <memory>
#include <mutex>
#include <unordered_map>

namespace orthofuse {
namespace ortho {
namespace internal {

template <typename Value>
class LruFrameCache {
 public:
  using Ptr = std::shared_ptr<const Value>;
  using Loader = std::function<Ptr(size_t)>;

  // capacity >= 1: frames kept when nobody uses them. Frames in use are never
  // evicted, so the cache may exceed capacity while more are in use.
  LruFrameCache(size_t capacity, Loader loader) : capacity_(capacity), loader_(std::move(loader)) {}

  // Like Get, but returns nullptr at once if another thread is loading frame
  // i (so a caller needing several frames can load others meanwhile and
  // Get this one later: the threads then decode in parallel).
  Ptr GetUnlessLoading(size_t i) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      auto it = entries_.find(i);
      if (it != entries_.end()) {
        std::shared_future<Ptr> f = it->second.value;
        if (f.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return nullptr;
        order_.splice(order_.begin(), order_, it->second.position);
        EvictLocked();
        lock.unlock();
        return f.get();
      }
    }
    return Get(i);  // absent: load it here (Get re-checks under the lock)
  }

  // Frame i, loading it if absent. A second caller asking for a frame that is
  // being loaded waits for that load. A loader exception is rethrown to every
  // waiting caller, and the frame is not cached.
  Ptr Get(size_t i) {
    std::unique_lock<std::mutex> lock(mutex_);
    auto it = entries_.find(i);
    if (it != entries_.end()) {
      order_.splice(order_.begin(), order_, it->second.position);
      std::shared_future<Ptr> f = it->second.value;
      EvictLocked();  // frames released since the last call
      lock.unlock();
      return f.get();
    }
    std::promise<Ptr> promise;
    Entry e;
    e.value = promise.get_future().share();
    order_.push_front(i);
    e.position = order_.begin();
    entries_.emplace(i, e);
    ++loads_;
    EvictLocked();
    lock.unlock();
    try {
      Ptr v = loader_(i);
      promise.set_value(v);
      return v;
    } catch (...) {
      promise.set_exception(std::current_exception());
      std::lock_guard<std::mutex> relock(mutex_);
      auto failed = entries_.find(i);
      if (failed != entries_.end()) {
        order_.erase(failed->second.position);
        entries_.erase(failed);
      }
      throw;
    }
  }

  // Drops frame i now if it is loaded and nobody uses it (its last user is
  // done: no need to wait for it to age out of the LRU order).
  void Release(size_t i) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = entries_.find(i);
    if (it == entries_.end()) return;
    const std::shared_future<Ptr>& f = it->second.value;
    if (f.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return;
    try {
      if (f.get().use_count() != 1) return;
    } catch (...) {
      return;
    }
    order_.erase(it->second.position);
    entries_.erase(it);
  }

  size_t loads() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return loads_;
  }
  size_t size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return entries_.size();
  }

 private:
  struct Entry {
    std::shared_future<Ptr> value;
    std::list<size_t>::iterator position;
  };

  // Drops least recently used frames that are loaded and not in use.
  void EvictLocked() {
    for (auto it = order_.end(); entries_.size() > capacity_ && it != order_.begin();) {
      --it;
      auto e = entries_.find(*it);
      const std::shared_future<Ptr>& f = e->second.value;
      const bool ready = f.wait_for(std::chrono::seconds(0)) == std::future_status::ready;
      // use_count 1: only the future holds the frame. A failed load is removed
      // by its loader.
      bool idle = false;
      if (ready) {
        try {
          idle = f.get().use_count() == 1;
        } catch (...) {
          idle = false;
        }
      }
      if (!idle) continue;
      it = order_.erase(it);
      entries_.erase(e);
    }
  }

  size_t capacity_;
  Loader loader_;
  mutable std::mutex mutex_;
  std::list<size_t> order_;  // most recently used first
  std::unordered_map<size_t, Entry> entries_;
  size_t loads_ = 0;
};

}  // namespace internal
}  // namespace ortho
}  // namespace orthofuse
