#include "orthofuse/sfm/track_builder.h"

#include <algorithm>
#include <iterator>
#include <numeric>
#include <sstream>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace sfm {
namespace {

constexpr const char* kMatchesName = "<pair matches>";

class UnionFind {
 public:
  explicit UnionFind(size_t n) : parent_(n), size_(n, 1) { std::iota(parent_.begin(), parent_.end(), 0); }
  uint32_t Find(uint32_t x) {
    while (parent_[x] != x) {
      parent_[x] = parent_[parent_[x]];
      x = parent_[x];
    }
    return x;
  }
  // Returns the new root.
  uint32_t Union(uint32_t a, uint32_t b) {
    a = Find(a);
    b = Find(b);
    if (a == b) return a;
    if (size_[a] < size_[b]) std::swap(a, b);
    parent_[b] = a;
    size_[a] += size_[b];
    return a;
  }
  void Reset(uint32_t x) {
    parent_[x] = x;
    size_[x] = 1;
  }

 private:
  std::vector<uint32_t> parent_;
  std::vector<uint32_t> size_;
};

struct Edge {
  uint32_t a, b;  // global node ids
  float distance;
};

}  // namespace

std::string TrackBuilderOptions::Validate() const {
  if (min_track_length < 2)
    return "min_track_length must be >= 2 (got " + std::to_string(min_track_length) + ")";
  return "";
}

double TrackSet::MeanTrackLength() const {
  if (tracks.empty()) return 0.0;
  size_t n = 0;
  for (const Track& t : tracks) n += t.elements.size();
  return static_cast<double>(n) / tracks.size();
}

TrackSet BuildTracks(const std::vector<size_t>& num_keypoints,
                     const std::vector<matching::PairMatches>& pairs, const TrackBuilderOptions& options) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("TrackBuilderOptions: " + problem);

  // Global node id = offset[image] + keypoint.
  std::vector<uint64_t> offset(num_keypoints.size() + 1, 0);
  for (size_t i = 0; i < num_keypoints.size(); ++i) offset[i + 1] = offset[i] + num_keypoints[i];
  const uint64_t num_nodes = offset.back();
  if (num_nodes >= 0xffffffffull) throw InputError(kMatchesName, 0, "too many keypoints (>= 2^32)");
  std::vector<image_t> node_image(num_nodes);
  for (size_t i = 0; i < num_keypoints.size(); ++i) {
    std::fill(node_image.begin() + offset[i], node_image.begin() + offset[i + 1], static_cast<image_t>(i));
  }

  TrackSet result;
  std::vector<Edge> edges;
  {
    size_t total = 0;
    for (const matching::PairMatches& pm : pairs) total += pm.verified ? pm.matches.size() : 0;
    edges.reserve(total);
  }
  for (size_t p = 0; p < pairs.size(); ++p) {
    const matching::PairMatches& pm = pairs[p];
    if (!pm.verified) continue;
    auto fail = [&](const std::string& what) {
      std::ostringstream m;
      m << "pair " << p << " (frames " << pm.frame_a << ", " << pm.frame_b << "): " << what;
      throw InputError(kMatchesName, 0, m.str());
    };
    if (pm.frame_a >= pm.frame_b) fail("frame_a must be < frame_b");
    if (pm.frame_b >= num_keypoints.size())
      fail("frame index out of range (" + std::to_string(num_keypoints.size()) + " frames)");
    for (size_t m = 0; m < pm.matches.size(); ++m) {
      const matching::FeatureMatch& fm = pm.matches[m];
      if (fm.a >= num_keypoints[pm.frame_a] || fm.b >= num_keypoints[pm.frame_b]) {
        fail("match " + std::to_string(m) + " keypoint index out of range (" + std::to_string(fm.a) + ", " +
             std::to_string(fm.b) + ")");
      }
      edges.push_back({static_cast<uint32_t>(offset[pm.frame_a] + fm.a),
                       static_cast<uint32_t>(offset[pm.frame_b] + fm.b), fm.distance});
    }
  }
  result.num_matches = edges.size();

  // 1. Plain union-find.
  UnionFind uf(num_nodes);
  for (const Edge& e : edges) uf.Union(e.a, e.b);

  // Components: the touched nodes grouped by root with a counting sort
  // (node ids are dense), so nodes stay in id order (= image order) inside a
  // component.
  std::vector<char> touched(num_nodes, 0);
  for (const Edge& e : edges) touched[e.a] = touched[e.b] = 1;
  std::vector<uint32_t> root_count(num_nodes + 1, 0);
  for (uint32_t n = 0; n < num_nodes; ++n) {
    if (touched[n]) ++root_count[uf.Find(n) + 1];
  }
  for (uint64_t n = 0; n < num_nodes; ++n) root_count[n + 1] += root_count[n];
  std::vector<uint32_t> grouped(root_count[num_nodes]);
  {
    std::vector<uint32_t> fill(root_count.begin(), root_count.end() - 1);
    for (uint32_t n = 0; n < num_nodes; ++n) {
      if (touched[n]) grouped[fill[uf.Find(n)]++] = n;
    }
  }
  auto element = [&](uint32_t n) {
    return TrackElement{node_image[n], static_cast<point2D_t>(n - offset[node_image[n]])};
  };

  std::vector<std::vector<TrackElement>> components;
  std::vector<char> conflicting(num_nodes, 0);  // by root
  for (uint32_t r = 0; r < num_nodes; ++r) {
    const uint32_t begin = root_count[r], end = root_count[r + 1];
    if (end - begin < 2) continue;
    ++result.num_components;
    bool conflict = false;
    for (uint32_t k = begin + 1; k < end && !conflict; ++k) {
      conflict = node_image[grouped[k]] == node_image[grouped[k - 1]];
    }
    if (conflict) {
      ++result.num_conflicting_components;
      conflicting[r] = 1;
    } else if (static_cast<int>(end - begin) >= options.min_track_length) {
      std::vector<TrackElement> t;
      t.reserve(end - begin);
      for (uint32_t k = begin; k < end; ++k) t.push_back(element(grouped[k]));
      components.push_back(std::move(t));
    }
  }

  // 2. Split the conflicting components: constrained greedy union over their
  // edges by increasing distance; a set keeps the sorted list of its images.
  if (options.split_conflicts && result.num_conflicting_components > 0) {
    // Local ids 0..m-1 for the nodes of conflicting components.
    std::vector<uint32_t> nodes;
    for (uint32_t r = 0; r < num_nodes; ++r) {
      if (conflicting[r])
        nodes.insert(nodes.end(), grouped.begin() + root_count[r], grouped.begin() + root_count[r + 1]);
    }
    std::sort(nodes.begin(), nodes.end());
    std::vector<uint32_t> local(num_nodes, 0);
    for (uint32_t i = 0; i < nodes.size(); ++i) local[nodes[i]] = i;
    std::vector<Edge> conflict_edges;  // in local ids
    for (const Edge& e : edges) {
      if (conflicting[uf.Find(e.a)]) conflict_edges.push_back({local[e.a], local[e.b], e.distance});
    }
    std::sort(conflict_edges.begin(), conflict_edges.end(), [](const Edge& x, const Edge& y) {
      return x.distance != y.distance ? x.distance < y.distance : (x.a != y.a ? x.a < y.a : x.b < y.b);
    });
    UnionFind split(nodes.size());
    // Sorted images of each set, indexed by the set's root.
    std::vector<std::vector<image_t>> set_images(nodes.size());
    for (uint32_t i = 0; i < nodes.size(); ++i) set_images[i] = {node_image[nodes[i]]};
    std::vector<image_t> merged;
    for (const Edge& e : conflict_edges) {
      const uint32_t ra = split.Find(e.a), rb = split.Find(e.b);
      if (ra == rb) continue;
      const std::vector<image_t>& ia = set_images[ra];
      const std::vector<image_t>& ib = set_images[rb];
      merged.clear();
      std::merge(ia.begin(), ia.end(), ib.begin(), ib.end(), std::back_inserter(merged));
      if (std::adjacent_find(merged.begin(), merged.end()) != merged.end()) {
        ++result.num_dropped_edges;
        continue;
      }
      const uint32_t root = split.Union(ra, rb);
      set_images[root].swap(merged);
      std::vector<image_t>().swap(set_images[root == ra ? rb : ra]);
    }
    std::vector<std::pair<uint32_t, uint32_t>> split_by_root;  // (root, local id): local ids keep node order
    split_by_root.reserve(nodes.size());
    for (uint32_t i = 0; i < nodes.size(); ++i) split_by_root.push_back({split.Find(i), i});
    std::sort(split_by_root.begin(), split_by_root.end());
    for (size_t i = 0; i < split_by_root.size();) {
      size_t j = i;
      while (j < split_by_root.size() && split_by_root[j].first == split_by_root[i].first) ++j;
      if (static_cast<int>(j - i) >= options.min_track_length) {
        std::vector<TrackElement> t;
        t.reserve(j - i);
        for (size_t k = i; k < j; ++k) t.push_back(element(nodes[split_by_root[k].second]));
        components.push_back(std::move(t));
        ++result.num_split_tracks;
      }
      i = j;
    }
  }

  // Deterministic order: by first element.
  std::sort(components.begin(), components.end(), [](const auto& x, const auto& y) {
    return x.front().image_id != y.front().image_id ? x.front().image_id < y.front().image_id
                                                    : x.front().point2D_idx < y.front().point2D_idx;
  });
  result.tracks.resize(components.size());
  for (size_t i = 0; i < components.size(); ++i) result.tracks[i].elements = std::move(components[i]);
  return result;
}

}  // namespace sfm
}  // namespace orthofuse
