#include "orthofuse/ortho/tile_cache.h"

#include <utility>

namespace orthofuse {
namespace ortho {

size_t CachedOrthoTile::bytes() const {
  size_t b =
      sizeof(CachedOrthoTile) + level1.size() + fingerprint.frames.size() * sizeof(TileFingerprint::Frame) +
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

std::vector<std::vector<int>> OrthoTileCache::TileFrameLists() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<std::vector<int>> out;
  for (const auto& [key, tile] : tiles_) {
    out.emplace_back();
    for (const TileFingerprint::Frame& f : tile.fingerprint.frames) out.back().push_back(f.index);
  }
  return out;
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
  vignetting_.clear();
  vignetting_frames_ = 0;
  has_vignetting_ = false;
  tile_bytes_ = reduced_bytes_ = 0;
  grid_gsd_m_ = 0;
}

double OrthoTileCache::grid_gsd_m() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return grid_gsd_m_;
}

void OrthoTileCache::SetGridGsd(double gsd_m) {
  std::lock_guard<std::mutex> lock(mutex_);
  grid_gsd_m_ = gsd_m;
}

const CachedOrthoTile* OrthoTileCache::Find(const TileKey& key) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = tiles_.find(key);
  return it == tiles_.end() ? nullptr : &it->second;
}

void OrthoTileCache::Store(const TileKey& key, CachedOrthoTile tile) {
  std::lock_guard<std::mutex> lock(mutex_);
  for (const TileFingerprint::Frame& f : tile.fingerprint.frames) rendered_gain_[f.index] = f.gain;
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

bool OrthoTileCache::Vignetting(std::vector<double>* vignetting, size_t* frames) const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!has_vignetting_) return false;
  *vignetting = vignetting_;
  *frames = vignetting_frames_;
  return true;
}

void OrthoTileCache::SetVignetting(const std::vector<double>& vignetting, size_t frames) {
  std::lock_guard<std::mutex> lock(mutex_);
  vignetting_ = vignetting;
  vignetting_frames_ = frames;
  has_vignetting_ = true;
}

FrameImage OrthoTileCache::FindReduced(size_t frame) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = reduced_.find(frame);
  return it == reduced_.end() ? FrameImage() : it->second;
}

void OrthoTileCache::StoreReduced(size_t frame, const FrameImage& reduced) {
  if (reduced.empty()) return;
  // Owned, packed copy: the loader's buffer may be a view of something larger.
  FrameImage copy =
      FrameImage::Copy(reduced.width, reduced.height, reduced.channels, reduced.data, reduced.stride_bytes);
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = reduced_.find(frame);
  if (it != reduced_.end()) reduced_bytes_ -= it->second.stride_bytes * it->second.height;
  reduced_bytes_ += copy.stride_bytes * copy.height;
  reduced_[frame] = std::move(copy);
}

}  // namespace ortho
}  // namespace orthofuse
