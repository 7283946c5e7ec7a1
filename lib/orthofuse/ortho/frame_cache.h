// Internal to the ortho module: a thread-safe cache of decoded,
// pre-processed frames, so the tiles in flight find their frames without
// decoding them again and at most about `capacity` frames are alive.
// Eviction: least recently used, or, with a NextUse oracle (the ortho knows
// every tile's frames before it renders), the idle frame needed furthest in
// the future first (Belady's policy: the fewest loads for a given capacity
// on a known access sequence), the most recently used among equals (the
// frames of one tile, needed again by its next chunk in the same order: the
// one used last is needed last).
#pragma once

#include <cstddef>
#include <algorithm>
#include <functional>
#include <future>
#include <list>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <utility>
#include <vector>

namespace orthofuse {
namespace ortho {
namespace internal {

template <typename Value>
class LruFrameCache {
 public:
  using Ptr = std::shared_ptr<const Value>;
  using Loader = std::function<Ptr(size_t)>;
  // When frame i is next needed (any increasing scale, e.g. the position of
  // its next tile in the render order); kNever: not again. Called under the
  // cache's lock, so it must not call the cache.
  using NextUse = std::function<size_t(size_t)>;
  static constexpr size_t kNever = static_cast<size_t>(-1);

  // capacity >= 1: frames kept when nobody uses them. Frames in use are never
  // evicted, so the cache may exceed capacity while more are in use.
  // next_use empty: least recently used first.
  LruFrameCache(size_t capacity, Loader loader, NextUse next_use = nullptr)
      : capacity_(capacity), loader_(std::move(loader)), next_use_(std::move(next_use)) {}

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

  // Whether entry e is loaded and nobody uses it (use_count 1: only the
  // future holds the frame; a failed load is removed by its loader).
  static bool Idle(const Entry& e) {
    const std::shared_future<Ptr>& f = e.value;
    if (f.wait_for(std::chrono::seconds(0)) != std::future_status::ready) return false;
    try {
      return f.get().use_count() == 1;
    } catch (...) {
      return false;
    }
  }

  // Drops idle frames while more than capacity are cached: least recently
  // used first, or with next_use_ the furthest next use first (most
  // recently used among equal ones).
  void EvictLocked() {
    if (entries_.size() <= capacity_) return;
    if (!next_use_) {
      for (auto it = order_.end(); entries_.size() > capacity_ && it != order_.begin();) {
        --it;
        auto e = entries_.find(*it);
        if (!Idle(e->second)) continue;
        it = order_.erase(it);
        entries_.erase(e);
      }
      return;
    }
    // Idle frames by next use, furthest first; stable: the recency order
    // (most recent first) decides among equal next uses.
    victims_.clear();
    for (auto it = order_.begin(); it != order_.end(); ++it) {
      auto e = entries_.find(*it);
      if (Idle(e->second)) victims_.push_back({next_use_(*it), it});
    }
    std::stable_sort(victims_.begin(), victims_.end(),
                     [](const Victim& a, const Victim& b) { return a.first > b.first; });
    for (size_t v = 0; v < victims_.size() && entries_.size() > capacity_; ++v) {
      entries_.erase(*victims_[v].second);
      order_.erase(victims_[v].second);
    }
  }

  using Victim = std::pair<size_t, std::list<size_t>::iterator>;  // (next use, position in order_)

  size_t capacity_;
  Loader loader_;
  NextUse next_use_;
  std::vector<Victim> victims_;  // EvictLocked's scratch
  mutable std::mutex mutex_;
  std::list<size_t> order_;  // most recently used first
  std::unordered_map<size_t, Entry> entries_;
  size_t loads_ = 0;
};

}  // namespace internal
}  // namespace ortho
}  // namespace orthofuse
