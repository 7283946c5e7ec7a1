#include "orthofuse/ortho/tile_cache.h"

#include <utility>

namespace orthofuse {
namespace ortho {

size_t CachedOrthoTile::bytes() const {
  size_t b = sizeof(CachedOrthoTile) + level1.size() +
             fingerprint.frames.size() * sizeof(TileFingerprint::Frame) +
             fingerprint.vignetting.size() * sizeof(double) + fingerprint.terrain_heights.size() * sizeof(float);
  for (const std::vector<uint8_t>& e : level0) b += e.size();
  return b;
}

size_t OrthoTileCache::num_tiles() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return tiles_.size();
}

size_t OrthoTileCache::TilesTouchedBy(int frame) const {
  std::lock_guard<std::mutex> lock(mutex_);
  size_t count = 0;
  for (const auto& [key, tile] : tiles_) {
    for (const TileFingerprint::Frame& f : tile.fingerprint.frames) count += f.index == frame;
  }
  return count;
}

size_t OrthoTileCache::bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return tile_bytes_ + reduced_bytes_;
}

void OrthoTileCache::Clear() {
  std::lock_guard<std::mutex> lock(mutex_);
  tiles_.clear();
  reduced_.clear();
  rendered_gain_.clear();
  tile_bytes_ = reduced_bytes_ = 0;
  grid_gsd_m_ = 0;
}

double OrthoTileCache::grid_gsd_m() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return grid_gsd_m_;
}

const CachedOrthoTile* OrthoTileCache::Find(const TileKey& key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = tiles_.find(key);
  return it == tiles_.end() ? nullptr : &it->second;
}

void OrthoTileCache::Store(const TileKey& key, CachedOrthoTile tile) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const TileFingerprint::Frame& f : tile.fingerprint.frames) rendered_gain_[f.index] = f.gain;
  grid_gsd_m_ = key.gsd_1e7 * 1e-7;
  tile_bytes_ += tile.bytes();
  auto it = tiles_.find(key);
  if (it != tiles_.end()) {
    tile_bytes_ -= it->second.bytes();
    it->second = std::move(tile);
  } else {
    tiles_.emplace(key, std::move(tile));
  }
}

std::unordered_map<int, double> OrthoTileCache::RenderedGains() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return rendered_gain_;
}

FrameImage OrthoTileCache::FindReduced(size_t frame) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = reduced_.find(frame);
  return it == reduced_.end() ? FrameImage() : it->second;
}

void OrthoTileCache::StoreReduced(size_t frame, const FrameImage& reduced) {
  if (reduced.empty()) return;
  // Owned, packed copy: the loader's buffer may be a view of something larger.
  FrameImage copy = FrameImage::Copy(reduced.width, reduced.height, reduced.channels, reduced.data,
                                     reduced.stride_bytes);
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = reduced_.find(frame);
  if (it != reduced_.end()) reduced_bytes_ -= it->second.stride_bytes * it->second.height;
  reduced_bytes_ += copy.stride_bytes * copy.height;
  reduced_[frame] = std::move(copy);
}

}  // namespace ortho
}  // namespace orthofuse
