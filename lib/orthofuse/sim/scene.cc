// Scene: analytic terrain and procedural farmland texture.
//
// Layout (field frame: u along FieldAzimuthRad(), v to its left):
//  - bands of width ~W between "u-edges" (lines u = B_i, jittered), each cut
//    into parcels of length ~L by "v-edges" (v = C_ij, jittered per band);
//    every edge is a plain grass margin, a dirt track (3.2 m, wheel ruts), or
//    (u-edges only) a hedgerow with a line of trees;
//  - parcel types: crop with faint rows (period 0.5-1.5 m), ploughed soil
//    (furrows), meadow, stubble; low-contrast base colours;
//  - scattered trees and woods on a 10 m cell lattice (density from a
//    low-frequency noise), buildings (gable roofs) on a 100 m lattice;
//  - `road`: a paved 6 m road with edge lines and a dashed centre line,
//    gently meandering along u near v = 3 m;
//  - cast shadows of trees and buildings (fixed sun) painted on the ground.
// All features come from hashing lattice indices with the scene seed, so the
// scene is unbounded and needs no storage.
#include <algorithm>
#include <cmath>
#include <vector>

#include "orthofuse/sim/random.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/sim/texture.h"

namespace orthofuse {
namespace sim {
namespace {

using internal::EdgeCoverage;
using internal::Fbm;
using internal::HashLattice;
using internal::LineCoverage;
using internal::SinusoidMtf;
using internal::Unit;
using internal::ValueNoise;

constexpr double kTreeCellM = 10.0;       // one candidate tree per cell
constexpr double kMaxTreeRadiusM = 4.0;   // crown radius + shadow offset <= cell
constexpr double kMaxShadowM = 5.5;       // cap of the cast-shadow offset (reach <= cell)
constexpr double kBuildingCellM = 100.0;  // one candidate building per cell
constexpr double kHedgeSpacingM = 7.0;
constexpr double kTrackHalfWidthM = 1.6;
constexpr double kMarginHalfWidthM = 0.4;
constexpr double kHedgeMarginHalfWidthM = 2.0;
constexpr double kRoadHalfWidthM = 3.0;
constexpr double kShoulderM = 0.8;
constexpr double kMinFootprintM = 0.003;   // finer footprints are clamped

enum ParcelType { kCrop = 0, kPloughed = 1, kMeadow = 2, kStubble = 3 };
enum EdgeKind { kPlainEdge = 0, kTrackEdge = 1, kHedgeEdge = 2 };

struct Wave {
  double amp, kx, ky, phase;
};

struct Tree {
  double x, y, r, h, ground_z;
  float tint;
  uint32_t hash;
};

struct Building {
  double cx, cy, cos_a, sin_a, half_len, half_wid, eave_h, ridge_h, ground_z;
  int roof;  // 0 tiles, 1 grey
  uint32_t hash;
};

struct Parcel {
  int64_t band = 0, index = 0;
  uint32_t hash = 0;
  double du0 = 0, du1 = 0, dv0 = 0, dv1 = 0;  // distance to the 4 edges, m
  int64_t edge_u0 = 0, edge_u1 = 0;          // band boundary ids (u = B_i)
  int kind_u0 = 0, kind_u1 = 0, kind_v0 = 0, kind_v1 = 0;
  double b_u0 = 0, b_u1 = 0;                  // u of the two band boundaries
  int type = 0;
};

// Trees and buildings that may touch a region, in a canonical order (by
// hash) so that compositing does not depend on how they were gathered.
struct Features {
  std::vector<Tree> trees;
  std::vector<Building> buildings;
  void Clear() {
    trees.clear();
    buildings.clear();
  }
};

inline Eigen::Vector3f Mix(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float t) {
  return a + (b - a) * t;
}

}  // namespace

struct Scene::Impl {
  SceneKind kind;
  uint64_t seed;
  uint32_t s_terrain, s_band, s_parcel, s_edge, s_tree, s_build, s_tex, s_wood;
  double field_az, cos_az, sin_az;
  double base_m = 0;
  Wave waves[4];
  int num_waves = 0;
  bool hill = false;
  double hill_amp = 0, hill_cx = 0, hill_cy = 0, hill_c = 1, hill_s = 0, hill_isx2 = 0, hill_isy2 = 0;
  double band_w = 80, parcel_l = 150;
  bool road = false;
  double road_v0 = 0, road_amp = 0, road_k = 0, road_phase = 0;
  Eigen::Vector2d sun_xy;          // unit vector towards the sun (horizontal)
  double shadow_per_m = 0.6;       // shadow offset per metre of object height

  Impl(SceneKind k, uint64_t s);

  // Field frame.
  void ToField(double x, double y, double* u, double* v) const {
    *u = cos_az * x + sin_az * y;
    *v = -sin_az * x + cos_az * y;
  }
  void FromField(double u, double v, double* x, double* y) const {
    *x = cos_az * u - sin_az * v;
    *y = sin_az * u + cos_az * v;
  }

  double Height(double x, double y, double* gx, double* gy) const;
  double BandBoundary(int64_t i) const {
    return (static_cast<double>(i) + 0.6 * (Unit(HashLattice(i, s_band)) - 0.5)) * band_w;
  }
  double ParcelBoundary(int64_t band, int64_t j) const {
    return (static_cast<double>(j) + 0.7 * (Unit(HashLattice(band, j, s_parcel)) - 0.5)) * parcel_l;
  }
  int UEdgeKind(int64_t i) const {
    const double p = Unit(HashLattice(i, s_edge), 1);
    return p < 0.5 ? kPlainEdge : (p < 0.75 ? kTrackEdge : kHedgeEdge);
  }
  int VEdgeKind(int64_t band, int64_t j) const {
    return Unit(HashLattice(band, j, s_edge), 2) < 0.7 ? kPlainEdge : kTrackEdge;
  }
  Parcel FindParcel(double u, double v) const;

  // Road: unsigned distance from the centreline (m) and along-road coordinate.
  double RoadDistance(double u, double v) const {
    const double ph = road_k * u + road_phase;
    const double slope = road_amp * road_k * std::cos(ph);
    return std::abs(v - (road_v0 + road_amp * std::sin(ph))) / std::sqrt(1.0 + slope * slope);
  }

  // Trees (with ground_z only if with_ground: it costs a terrain evaluation).
  bool TreeInCell(int64_t ci, int64_t cj, Tree* t, bool with_ground) const;
  bool HedgeTree(int64_t edge, double b_u, int64_t k, Tree* t, bool with_ground) const;
  // Calls f(tree) for every tree whose crown or shadow may reach (x, y).
  // Every tree and building whose crown, roof, yard or shadow may reach a
  // point of the box [xmin, xmax] x [ymin, ymax] grown by `grow_m`.
  void Gather(double xmin, double xmax, double ymin, double ymax, double grow_m, bool with_ground,
              Features* out) const;
  bool BuildingInCell(int64_t bi, int64_t bj, Building* b) const;

  static double CrownSemiAxisZ(const Tree& t) { return 0.45 * t.h; }
  double CrownCentreZ(const Tree& t) const { return t.ground_z + t.h - CrownSemiAxisZ(t); }
  double RoofZ(const Building& b, double x, double y) const;
  double Surface(double x, double y, SurfaceType* type) const;
  bool RaySurface(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_t, double t_ground, double* t,
                  SurfaceType* type) const;
  double Crop(double x, double y) const;
  Eigen::Vector3f Shade(double x, double y, double fp, const Features& features) const;
};

Scene::Impl::Impl(SceneKind k, uint64_t s) : kind(k), seed(s) {
  const uint64_t base = internal::SubSeed(s, internal::kStreamScene, static_cast<uint64_t>(k));
  auto sub = [&](uint64_t i) { return static_cast<uint32_t>(internal::Mix64(base + i)); };
  s_terrain = sub(1);
  s_band = sub(2);
  s_parcel = sub(3);
  s_edge = sub(4);
  s_tree = sub(5);
  s_build = sub(6);
  s_tex = sub(7);
  s_wood = sub(8);
  internal::Rng rng(base);
  field_az = rng.Uniform(0.0, M_PI);
  cos_az = std::cos(field_az);
  sin_az = std::sin(field_az);
  band_w = rng.Uniform(60.0, 100.0);
  parcel_l = rng.Uniform(110.0, 200.0);
  const double sun_az = rng.Uniform(0.0, 2.0 * M_PI);
  sun_xy = {std::cos(sun_az), std::sin(sun_az)};
  const double sun_elev = rng.Uniform(50.0, 65.0) * M_PI / 180.0;
  shadow_per_m = 1.0 / std::tan(sun_elev);

  auto add_waves = [&](const std::vector<double>& amps, double lambda_min, double lambda_max) {
    num_waves = 0;
    for (double a : amps) {
      const double lambda = rng.Uniform(lambda_min, lambda_max);
      const double dir = rng.Uniform(0.0, 2.0 * M_PI);
      waves[num_waves++] = {a, 2.0 * M_PI / lambda * std::cos(dir), 2.0 * M_PI / lambda * std::sin(dir),
                            rng.Uniform(0.0, 2.0 * M_PI)};
    }
  };
  switch (kind) {
    case SceneKind::kRoad:
      base_m = 14.0;  // heights in [10, 18]
      add_waves({1.6, 1.2, 0.8, 0.4}, 280.0, 800.0);
      road = true;
      road_v0 = rng.Uniform(1.0, 5.0);
      road_amp = rng.Uniform(3.0, 6.0);
      road_k = 2.0 * M_PI / rng.Uniform(500.0, 900.0);
      road_phase = rng.Uniform(0.0, 2.0 * M_PI);
      break;
    case SceneKind::kHill:
      base_m = 20.5;  // heights in ~[20, 33]
      add_waves({0.5, 0.3, 0.2}, 150.0, 400.0);
      hill = true;
      hill_amp = 11.5;
      hill_cx = rng.Uniform(-30.0, 30.0);
      hill_cy = rng.Uniform(-30.0, 30.0);
      {
        const double a = rng.Uniform(0.0, M_PI);
        hill_c = std::cos(a);
        hill_s = std::sin(a);
        const double sx = rng.Uniform(110.0, 150.0), sy = rng.Uniform(90.0, 130.0);
        hill_isx2 = 1.0 / (sx * sx);
        hill_isy2 = 1.0 / (sy * sy);
      }
      break;
    case SceneKind::kFlat:
      base_m = 5.0;
      add_waves({0.1, 0.05}, 300.0, 600.0);
      break;
  }
}

double Scene::Impl::Height(double x, double y, double* gx, double* gy) const {
  double h = base_m, dx = 0, dy = 0;
  for (int i = 0; i < num_waves; ++i) {
    const Wave& w = waves[i];
    const double ph = w.kx * x + w.ky * y + w.phase;
    if (gx == nullptr && gy == nullptr) {
      h += w.amp * std::sin(ph);
      continue;
    }
    h += w.amp * std::sin(ph);
    const double c = w.amp * std::cos(ph);
    dx += c * w.kx;
    dy += c * w.ky;
  }
  if (hill) {
    const double ex = x - hill_cx, ey = y - hill_cy;
    const double a = hill_c * ex + hill_s * ey, b = -hill_s * ex + hill_c * ey;
    const double e = hill_amp * std::exp(-0.5 * (a * a * hill_isx2 + b * b * hill_isy2));
    h += e;
    const double da = -e * a * hill_isx2, db = -e * b * hill_isy2;
    dx += da * hill_c - db * hill_s;
    dy += da * hill_s + db * hill_c;
  }
  if (gx) *gx = dx;
  if (gy) *gy = dy;
  return h;
}

Parcel Scene::Impl::FindParcel(double u, double v) const {
  Parcel p;
  int64_t i = static_cast<int64_t>(std::floor(u / band_w));
  while (u < BandBoundary(i)) --i;
  while (u >= BandBoundary(i + 1)) ++i;
  p.band = i;
  p.b_u0 = BandBoundary(i);
  p.b_u1 = BandBoundary(i + 1);
  p.du0 = u - p.b_u0;
  p.du1 = p.b_u1 - u;
  p.edge_u0 = i;
  p.edge_u1 = i + 1;
  int64_t j = static_cast<int64_t>(std::floor(v / parcel_l));
  while (v < ParcelBoundary(i, j)) --j;
  while (v >= ParcelBoundary(i, j + 1)) ++j;
  p.index = j;
  p.dv0 = v - ParcelBoundary(i, j);
  p.dv1 = ParcelBoundary(i, j + 1) - v;
  p.kind_u0 = UEdgeKind(i);
  p.kind_u1 = UEdgeKind(i + 1);
  p.kind_v0 = VEdgeKind(i, j);
  p.kind_v1 = VEdgeKind(i, j + 1);
  p.hash = HashLattice(i, j, s_parcel ^ 0x5bd1e995u);
  const double t = Unit(p.hash, 0);
  p.type = t < 0.45 ? kCrop : (t < 0.62 ? kPloughed : (t < 0.87 ? kMeadow : kStubble));
  return p;
}

bool Scene::Impl::TreeInCell(int64_t ci, int64_t cj, Tree* t, bool with_ground) const {
  const uint32_t h = HashLattice(ci, cj, s_tree);
  const double p = Unit(h, 0);
  if (p > 0.5) return false;  // above the densest woods
  const double x = (static_cast<double>(ci) + Unit(h, 1)) * kTreeCellM;
  const double y = (static_cast<double>(cj) + Unit(h, 2)) * kTreeCellM;
  const float wood = ValueNoise(x / 140.0, y / 140.0, s_wood);
  const double density = 0.03 + 0.47 * internal::Smoothstep(0.30f, 0.45f, wood);
  if (p >= density) return false;
  if (road) {
    double u, v;
    ToField(x, y, &u, &v);
    if (RoadDistance(u, v) < kRoadHalfWidthM + kShoulderM + kMaxTreeRadiusM) return false;
  }
  t->x = x;
  t->y = y;
  t->r = 2.0 + 2.0 * Unit(h, 3);
  t->h = 6.0 + 7.0 * Unit(h, 4);
  t->tint = static_cast<float>(0.8 + 0.4 * Unit(h, 5));
  t->hash = h;
  t->ground_z = with_ground ? Height(t->x, t->y, nullptr, nullptr) : 0.0;
  return true;
}

bool Scene::Impl::HedgeTree(int64_t edge, double b_u, int64_t k, Tree* t, bool with_ground) const {
  const uint32_t h = HashLattice(edge, k, s_tree ^ 0x68e31da4u);
  if (Unit(h, 0) > 0.8) return false;  // gaps in the hedgerow
  const double u = b_u + 1.2 * (Unit(h, 1) - 0.5);
  const double v = (static_cast<double>(k) + 0.6 * (Unit(h, 2) - 0.5)) * kHedgeSpacingM;
  if (road && RoadDistance(u, v) < kRoadHalfWidthM + kShoulderM + kMaxTreeRadiusM) return false;
  FromField(u, v, &t->x, &t->y);
  t->r = 2.0 + 1.5 * Unit(h, 3);
  t->h = 5.0 + 6.0 * Unit(h, 4);
  t->tint = static_cast<float>(0.8 + 0.4 * Unit(h, 5));
  t->hash = h;
  t->ground_z = with_ground ? Height(t->x, t->y, nullptr, nullptr) : 0.0;
  return true;
}

void Scene::Impl::Gather(double xmin, double xmax, double ymin, double ymax, double grow_m, bool with_ground,
                         Features* out) const {
  out->Clear();
  // Reach of a tree: crown radius (x1.13 raggedness) or shadow offset + radius.
  const double reach = kMaxTreeRadiusM * 1.13 + kMaxShadowM + grow_m;
  Tree t;
  const int64_t ci0 = static_cast<int64_t>(std::floor((xmin - reach) / kTreeCellM));
  const int64_t ci1 = static_cast<int64_t>(std::floor((xmax + reach) / kTreeCellM));
  const int64_t cj0 = static_cast<int64_t>(std::floor((ymin - reach) / kTreeCellM));
  const int64_t cj1 = static_cast<int64_t>(std::floor((ymax + reach) / kTreeCellM));
  for (int64_t cj = cj0; cj <= cj1; ++cj) {
    for (int64_t ci = ci0; ci <= ci1; ++ci) {
      if (TreeInCell(ci, cj, &t, with_ground)) out->trees.push_back(t);
    }
  }
  // Hedgerows: band boundaries within reach of the box (in the field frame).
  double umin = 1e300, umax = -1e300, vmin = 1e300, vmax = -1e300;
  for (double x : {xmin, xmax}) {
    for (double y : {ymin, ymax}) {
      double u, v;
      ToField(x, y, &u, &v);
      umin = std::min(umin, u);
      umax = std::max(umax, u);
      vmin = std::min(vmin, v);
      vmax = std::max(vmax, v);
    }
  }
  umin -= reach + 1.0;
  umax += reach + 1.0;
  vmin -= reach + 1.0;
  vmax += reach + 1.0;
  for (int64_t i = static_cast<int64_t>(std::floor(umin / band_w)) - 1;
       i <= static_cast<int64_t>(std::floor(umax / band_w)) + 1; ++i) {
    const double b_u = BandBoundary(i);
    if (b_u < umin || b_u > umax || UEdgeKind(i) != kHedgeEdge) continue;
    for (int64_t k = static_cast<int64_t>(std::floor(vmin / kHedgeSpacingM)) - 1;
         k <= static_cast<int64_t>(std::floor(vmax / kHedgeSpacingM)) + 1; ++k) {
      if (HedgeTree(i, b_u, k, &t, with_ground)) out->trees.push_back(t);
    }
  }
  std::sort(out->trees.begin(), out->trees.end(), [](const Tree& a, const Tree& b) {
    return a.hash != b.hash ? a.hash < b.hash : (a.x != b.x ? a.x < b.x : a.y < b.y);
  });
  // Buildings (with yard and shadow) stay inside their own cell.
  Building bd;
  for (int64_t bj = static_cast<int64_t>(std::floor((ymin - grow_m) / kBuildingCellM));
       bj <= static_cast<int64_t>(std::floor((ymax + grow_m) / kBuildingCellM)); ++bj) {
    for (int64_t bi = static_cast<int64_t>(std::floor((xmin - grow_m) / kBuildingCellM));
         bi <= static_cast<int64_t>(std::floor((xmax + grow_m) / kBuildingCellM)); ++bi) {
      if (BuildingInCell(bi, bj, &bd)) out->buildings.push_back(bd);
    }
  }
}

bool Scene::Impl::BuildingInCell(int64_t bi, int64_t bj, Building* b) const {
  const uint32_t h = HashLattice(bi, bj, s_build);
  if (Unit(h, 0) > 0.25) return false;
  b->cx = (static_cast<double>(bi) + 0.25 + 0.5 * Unit(h, 1)) * kBuildingCellM;
  b->cy = (static_cast<double>(bj) + 0.25 + 0.5 * Unit(h, 2)) * kBuildingCellM;
  if (road) {
    double u, v;
    ToField(b->cx, b->cy, &u, &v);
    if (RoadDistance(u, v) < 22.0) return false;
  }
  const double a = field_az + (Unit(h, 3) < 0.5 ? 0.0 : 0.5 * M_PI) + 0.2 * (Unit(h, 4) - 0.5);
  b->cos_a = std::cos(a);
  b->sin_a = std::sin(a);
  b->half_len = 5.0 + 6.0 * Unit(h, 5);
  b->half_wid = 3.5 + 3.0 * Unit(h, 6);
  b->eave_h = 3.0 + 2.5 * Unit(h, 7);
  b->ridge_h = b->eave_h + 1.5 + 2.0 * Unit(h, 8);
  b->roof = Unit(h, 9) < 0.65 ? 0 : 1;
  b->hash = h;
  b->ground_z = Height(b->cx, b->cy, nullptr, nullptr);
  return true;
}

double Scene::Impl::Surface(double x, double y, SurfaceType* type) const {
  double top = Height(x, y, nullptr, nullptr);
  SurfaceType what = SurfaceType::kGround;
  thread_local Features features;
  Gather(x, x, y, y, 0.0, true, &features);
  for (const Tree& t : features.trees) {
    const double d2 = (x - t.x) * (x - t.x) + (y - t.y) * (y - t.y);
    if (d2 >= t.r * t.r) continue;
    const double z = CrownCentreZ(t) + CrownSemiAxisZ(t) * std::sqrt(1.0 - d2 / (t.r * t.r));
    if (z > top) {
      top = z;
      what = SurfaceType::kCanopy;
    }
  }
  for (const Building& b : features.buildings) {
    const double z = RoofZ(b, x, y);
    if (z > top) {
      top = z;
      what = SurfaceType::kRoof;
    }
  }
  if (type) *type = what;
  return top;
}

double Scene::Impl::RoofZ(const Building& b, double x, double y) const {
  const double lx = b.cos_a * (x - b.cx) + b.sin_a * (y - b.cy);
  const double ly = -b.sin_a * (x - b.cx) + b.cos_a * (y - b.cy);
  if (std::abs(lx) >= b.half_len || std::abs(ly) >= b.half_wid) return -1e300;
  return b.ground_z + b.ridge_h - (b.ridge_h - b.eave_h) * std::abs(ly) / b.half_wid;
}

bool Scene::Impl::RaySurface(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double max_t, double t_ground,
                             double* t_out, SurfaceType* type) const {
  // Only the part of the ray less than kCeiling above the ground hit can meet
  // a crown or a roof (tallest object 13 m, plus the terrain rise along it).
  constexpr double kCeiling = 22.0;
  const double t_a = std::max(0.0, t_ground + kCeiling / d.z());  // d.z() < 0
  double best = t_ground;
  SurfaceType what = SurfaceType::kGround;
  const Eigen::Vector3d pa = o + t_a * d, pb = o + t_ground * d;
  const double xmin = std::min(pa.x(), pb.x()), xmax = std::max(pa.x(), pb.x());
  const double ymin = std::min(pa.y(), pb.y()), ymax = std::max(pa.y(), pb.y());
  const double sx = pb.x() - pa.x(), sy = pb.y() - pa.y(), s2 = sx * sx + sy * sy;
  auto test_tree = [&](Tree t) {
    // Cheap 2D rejection first: the crown must reach the corridor's trace.
    const double f = s2 > 0 ? std::clamp(((t.x - pa.x()) * sx + (t.y - pa.y()) * sy) / s2, 0.0, 1.0) : 0.0;
    const double qx = pa.x() + f * sx - t.x, qy = pa.y() + f * sy - t.y;
    if (qx * qx + qy * qy > t.r * t.r) return;
    t.ground_z = Height(t.x, t.y, nullptr, nullptr);
    const double c = CrownSemiAxisZ(t);
    const Eigen::Vector3d inv(1.0 / t.r, 1.0 / t.r, 1.0 / c);
    const Eigen::Vector3d oc = (o - Eigen::Vector3d(t.x, t.y, CrownCentreZ(t))).cwiseProduct(inv);
    const Eigen::Vector3d dc = d.cwiseProduct(inv);
    const double qa = dc.squaredNorm(), qb = 2.0 * oc.dot(dc), qc = oc.squaredNorm() - 1.0;
    const double disc = qb * qb - 4.0 * qa * qc;
    if (disc <= 0) return;
    const double te = (-qb - std::sqrt(disc)) / (2.0 * qa);
    if (te > 0 && te < best) {
      best = te;
      what = SurfaceType::kCanopy;
    }
  };
  // Scattered trees: every cell overlapping the corridor grown by the radius.
  const int64_t ci0 = static_cast<int64_t>(std::floor((xmin - kMaxTreeRadiusM) / kTreeCellM));
  const int64_t ci1 = static_cast<int64_t>(std::floor((xmax + kMaxTreeRadiusM) / kTreeCellM));
  const int64_t cj0 = static_cast<int64_t>(std::floor((ymin - kMaxTreeRadiusM) / kTreeCellM));
  const int64_t cj1 = static_cast<int64_t>(std::floor((ymax + kMaxTreeRadiusM) / kTreeCellM));
  Tree t;
  for (int64_t cj = cj0; cj <= cj1; ++cj) {
    for (int64_t ci = ci0; ci <= ci1; ++ci) {
      if (TreeInCell(ci, cj, &t, false)) test_tree(t);
    }
  }
  // Hedgerow trees along band boundaries crossing the corridor's field-frame box.
  double ua, va, ub, vb;
  ToField(pa.x(), pa.y(), &ua, &va);
  ToField(pb.x(), pb.y(), &ub, &vb);
  const double umin = std::min(ua, ub) - kMaxTreeRadiusM - 1.0, umax = std::max(ua, ub) + kMaxTreeRadiusM + 1.0;
  const double vmin = std::min(va, vb) - kMaxTreeRadiusM - 1.0, vmax = std::max(va, vb) + kMaxTreeRadiusM + 1.0;
  for (int64_t i = static_cast<int64_t>(std::floor(umin / band_w)) - 1;
       i <= static_cast<int64_t>(std::floor(umax / band_w)) + 1; ++i) {
    const double b_u = BandBoundary(i);
    if (b_u < umin || b_u > umax || UEdgeKind(i) != kHedgeEdge) continue;
    for (int64_t k = static_cast<int64_t>(std::floor(vmin / kHedgeSpacingM)) - 1;
         k <= static_cast<int64_t>(std::floor(vmax / kHedgeSpacingM)) + 1; ++k) {
      if (HedgeTree(i, b_u, k, &t, false)) test_tree(t);
    }
  }
  // Buildings: march the corridor inside each building's rectangle.
  Building b;
  for (int64_t bj = static_cast<int64_t>(std::floor(ymin / kBuildingCellM));
       bj <= static_cast<int64_t>(std::floor(ymax / kBuildingCellM)); ++bj) {
    for (int64_t bi = static_cast<int64_t>(std::floor(xmin / kBuildingCellM));
         bi <= static_cast<int64_t>(std::floor(xmax / kBuildingCellM)); ++bi) {
      if (!BuildingInCell(bi, bj, &b)) continue;
      // Slab test against the building's box (local x, local y, height).
      double t0 = t_a, t1 = best;
      const double ox = o.x() - b.cx, oy = o.y() - b.cy;
      const double lo_[3] = {b.cos_a * ox + b.sin_a * oy, -b.sin_a * ox + b.cos_a * oy, o.z() - b.ground_z};
      const double ld_[3] = {b.cos_a * d.x() + b.sin_a * d.y(), -b.sin_a * d.x() + b.cos_a * d.y(), d.z()};
      const double lim_lo[3] = {-b.half_len, -b.half_wid, -1.0}, lim_hi[3] = {b.half_len, b.half_wid, b.ridge_h};
      for (int a = 0; a < 3 && t0 < t1; ++a) {
        if (std::abs(ld_[a]) < 1e-12) {
          if (lo_[a] < lim_lo[a] || lo_[a] > lim_hi[a]) t1 = t0;
          continue;
        }
        double ta = (lim_lo[a] - lo_[a]) / ld_[a], tb = (lim_hi[a] - lo_[a]) / ld_[a];
        if (ta > tb) std::swap(ta, tb);
        t0 = std::max(t0, ta);
        t1 = std::min(t1, tb);
      }
      if (!(t0 < t1)) continue;
      const double step = 0.05;
      double prev = t0;
      for (double s = t0; s <= t1 + step; s += step) {
        const Eigen::Vector3d p = o + s * d;
        if (p.z() <= RoofZ(b, p.x(), p.y())) {
          double lo = prev, hi = s;  // bisection between outside and inside
          for (int it = 0; it < 20; ++it) {
            const double mid = 0.5 * (lo + hi);
            const Eigen::Vector3d q = o + mid * d;
            (q.z() <= RoofZ(b, q.x(), q.y()) ? hi : lo) = mid;
          }
          if (hi < best) {
            best = hi;
            what = SurfaceType::kRoof;
          }
          break;
        }
        prev = s;
      }
    }
  }
  if (!(best > 0 && best <= max_t)) return false;
  *t_out = best;
  *type = what;
  return true;
}

double Scene::Impl::Crop(double x, double y) const {
  double u, v;
  ToField(x, y, &u, &v);
  const Parcel p = FindParcel(u, v);
  if (road && RoadDistance(u, v) < kRoadHalfWidthM + kShoulderM) return 0.0;
  const double d_edge = std::min(std::min(p.du0, p.du1), std::min(p.dv0, p.dv1));
  if (d_edge < kTrackHalfWidthM) return 0.0;
  switch (p.type) {
    case kCrop: return 0.25 + 0.65 * Unit(p.hash, 7);
    case kMeadow: return 0.10 + 0.15 * Unit(p.hash, 7);
    case kStubble: return 0.08;
    default: return 0.0;
  }
}

Eigen::Vector3f Scene::Impl::Shade(double x, double y, double fp, const Features& features) const {
  double u, v;
  ToField(x, y, &u, &v);
  const Parcel p = FindParcel(u, v);
  const uint32_t ph = p.hash;
  auto jitter = [&](int k, float amp) { return 1.0f + amp * static_cast<float>(Unit(ph, k) - 0.5) * 2.0f; };

  // Parcel base colour (linear RGB) with low contrast between parcels.
  Eigen::Vector3f col;
  float tex_amp = 0.14f;
  switch (p.type) {
    case kCrop:
      col = Unit(ph, 1) < 0.7 ? Eigen::Vector3f(0.070f, 0.108f, 0.042f) : Eigen::Vector3f(0.115f, 0.128f, 0.052f);
      tex_amp = 0.13f;
      break;
    case kPloughed:
      col = {0.130f, 0.100f, 0.072f};
      tex_amp = 0.20f;
      break;
    case kMeadow:
      col = {0.085f, 0.113f, 0.050f};
      tex_amp = 0.16f;
      break;
    default:
      col = {0.205f, 0.178f, 0.110f};
      tex_amp = 0.15f;
      break;
  }
  const float bright = jitter(2, 0.12f);
  col = col.cwiseProduct(Eigen::Vector3f(jitter(3, 0.05f), jitter(4, 0.05f), jitter(5, 0.05f))) * bright;

  // Within-field variation (moisture, growth) at 10-40 m.
  col *= 1.0f + 0.10f * Fbm(x, y, fp, 40.0, 3, 0.6f, s_tex + 11u);

  // Rows: crop rows (0.5-1.5 m, faint) or plough furrows (0.3-0.45 m).
  if (p.type == kCrop || p.type == kPloughed) {
    const double period = p.type == kCrop ? 0.5 + 1.0 * Unit(ph, 6) : 0.30 + 0.15 * Unit(ph, 6);
    const float amp = p.type == kCrop ? 0.05f + 0.07f * static_cast<float>(Unit(ph, 8)) : 0.10f;
    const float mtf = SinusoidMtf(period, fp);
    if (mtf > 0) {
      const bool along_u = Unit(ph, 9) < 0.5;
      const double wobble = 0.12 * ValueNoise(x / 6.0, y / 6.0, s_tex + 23u);
      const double s = (along_u ? v : u) + wobble;
      col *= 1.0f + amp * mtf * static_cast<float>(std::cos(2.0 * M_PI * s / period));
    }
  }

  // Edges: grass margins, dirt tracks, hedgerow margins.
  const Eigen::Vector3f margin_col(0.078f, 0.108f, 0.048f);
  const Eigen::Vector3f dirt_col(0.200f, 0.165f, 0.120f);
  auto edge = [&](double d, int kind) {
    if (kind == kTrackEdge) {
      const float cov = EdgeCoverage(kTrackHalfWidthM - d, fp);
      if (cov <= 0) return;
      Eigen::Vector3f track = dirt_col;
      const float rut = LineCoverage(d - 0.8, 0.35, fp);
      const float mid = LineCoverage(d, 0.5, fp);
      track *= 1.0f - 0.22f * rut;
      track = Mix(track, margin_col * 1.1f, 0.6f * mid);
      col = Mix(col, track, cov);
      tex_amp = tex_amp + (0.20f - tex_amp) * cov;
    } else {
      const double hw = kind == kHedgeEdge ? kHedgeMarginHalfWidthM : kMarginHalfWidthM;
      const float cov = EdgeCoverage(hw - d, fp);
      if (cov > 0) col = Mix(col, margin_col, cov);
    }
  };
  edge(p.du0, p.kind_u0);
  edge(p.du1, p.kind_u1);
  edge(p.dv0, p.kind_v0);
  edge(p.dv1, p.kind_v1);

  // Road: asphalt, gravel shoulders, edge lines and a dashed centre line.
  if (road) {
    const double d = RoadDistance(u, v);
    if (d < kRoadHalfWidthM + kShoulderM + fp) {
      const Eigen::Vector3f gravel(0.165f, 0.150f, 0.125f);
      Eigen::Vector3f asphalt(0.068f, 0.068f, 0.073f);
      const Eigen::Vector3f paint(0.55f, 0.55f, 0.51f);
      asphalt = Mix(asphalt, paint, LineCoverage(d - 2.8, 0.15, fp));
      // Dashes 3 m long every 9 m along the road (u is ~arc length).
      const double a = u - 9.0 * std::floor(u / 9.0);
      const float dash = std::min(LineCoverage(a - 1.5, 3.0, fp) + LineCoverage(a - 10.5, 3.0, fp), 1.0f);
      asphalt = Mix(asphalt, paint, dash * LineCoverage(d, 0.15, fp));
      Eigen::Vector3f road_col = Mix(gravel, asphalt, EdgeCoverage(kRoadHalfWidthM - d, fp));
      const float cov = EdgeCoverage(kRoadHalfWidthM + kShoulderM - d, fp);
      col = Mix(col, road_col, cov);
      tex_amp = tex_amp + (0.09f - tex_amp) * cov;
    }
  }

  // Texture (soil, plants, gravel): 3.2-0.8 m patches and 0.8-0.1 m grain,
  // the grain with ~8 % linear (~3.5 % sRGB) contrast: features at 3.5 cm GSD.
  col *= 1.0f + tex_amp * (0.8f * Fbm(x, y, fp, 3.2, 3, 0.8f, s_tex + 31u) +
                           4.0f * Fbm(x, y, fp, 0.8, 4, 0.9f, s_tex + 37u));

  // Buildings: gravel yard, cast shadow, gable roof with tiles and a ridge.
  for (const Building& b : features.buildings) {
    const double ex = x - b.cx, ey = y - b.cy;
    const double lx = b.cos_a * ex + b.sin_a * ey, ly = -b.sin_a * ex + b.cos_a * ey;
    const double yard = std::min(b.half_len + 4.0 - std::abs(lx), b.half_wid + 4.0 - std::abs(ly));
    const float ycov = EdgeCoverage(yard, fp);
    if (ycov > 0) {
      col = Mix(col, Eigen::Vector3f(0.17f, 0.16f, 0.14f) *
                         (1.0f + 0.3f * Fbm(x, y, fp, 0.8, 3, 0.8f, s_tex + 41u)), ycov);
      // Shadow: the footprint swept along the shadow offset (5 samples).
      const double off = std::min(b.ridge_h * shadow_per_m, kMaxShadowM);
      float scov = 0;
      for (int k = 1; k <= 5; ++k) {
        const double sx = ex + 0.2 * k * off * sun_xy.x(), sy = ey + 0.2 * k * off * sun_xy.y();
        const double slx = b.cos_a * sx + b.sin_a * sy, sly = -b.sin_a * sx + b.cos_a * sy;
        scov = std::max(scov, EdgeCoverage(std::min(b.half_len - std::abs(slx), b.half_wid - std::abs(sly)),
                                           std::max(fp, 0.15)));
      }
      col *= 1.0f - 0.55f * scov;
      const float rcov = EdgeCoverage(std::min(b.half_len - std::abs(lx), b.half_wid - std::abs(ly)), fp);
      if (rcov > 0) {
        Eigen::Vector3f roof = b.roof == 0 ? Eigen::Vector3f(0.25f, 0.095f, 0.060f)
                                           : Eigen::Vector3f(0.150f, 0.150f, 0.160f);
        // Side facing the sun is brighter.
        const double nside = ly >= 0 ? 1.0 : -1.0;
        const double nx = -b.sin_a * nside, ny = b.cos_a * nside;
        roof *= static_cast<float>(0.85 + 0.3 * (nx * sun_xy.x() + ny * sun_xy.y()));
        const float tiles = SinusoidMtf(0.33, fp);
        roof *= 1.0f + 0.12f * tiles * static_cast<float>(std::cos(2.0 * M_PI * ly / 0.33));
        roof = Mix(roof, Eigen::Vector3f(0.3f, 0.3f, 0.3f), 0.6f * LineCoverage(ly, 0.3, fp));
        roof *= 1.0f + 0.15f * Fbm(x, y, fp, 2.0, 4, 0.7f, s_tex + 43u);
        col = Mix(col, roof, rcov);
      }
    }
  }

  // Trees: shadows first, then crowns (flat on the ground).
  const std::vector<Tree>& trees = features.trees;
  const int n = static_cast<int>(trees.size());
  if (n > 0) {
    // The crown's shadow is swept from below the crown (its bottom, 0.1 h)
    // to the offset of its top: a capsule with a soft, ragged edge.
    float shadow = 0;
    const double soft = std::max(fp, 0.25);
    for (int i = 0; i < n; ++i) {
      const Tree& t = trees[i];
      const double off = std::min(t.h * shadow_per_m, kMaxShadowM);
      const double ax = t.x - 0.1 * off * sun_xy.x(), ay = t.y - 0.1 * off * sun_xy.y();
      const double bx = -0.9 * off * sun_xy.x(), by = -0.9 * off * sun_xy.y();  // segment a -> a + b
      const double px = x - ax, py = y - ay;
      const double s = std::clamp((px * bx + py * by) / (bx * bx + by * by + 1e-12), 0.0, 1.0);
      const double qx = px - s * bx, qy = py - s * by;
      if (qx * qx + qy * qy > (1.3 * t.r + soft) * (1.3 * t.r + soft)) continue;
      const double dist = std::sqrt(qx * qx + qy * qy);
      const double r_eff = t.r * (0.95 + 0.12 * ValueNoise(x / 0.9, y / 0.9, t.hash + 7u));
      shadow = std::max(shadow, EdgeCoverage(r_eff - dist, soft));
    }
    col *= 1.0f - 0.5f * shadow;
    for (int i = 0; i < n; ++i) {
      const Tree& t = trees[i];
      const double dx = x - t.x, dy = y - t.y;
      if (dx * dx + dy * dy > (t.r * 1.25 + fp) * (t.r * 1.25 + fp)) continue;
      const double d = std::sqrt(dx * dx + dy * dy);
      const double r_eff = t.r * (1.0 + 0.13 * ValueNoise(x / 0.9, y / 0.9, t.hash));
      const float cov = EdgeCoverage(r_eff - d, fp);
      if (cov <= 0) continue;
      const float sunlit = std::clamp(static_cast<float>(0.5 + 0.5 * (dx * sun_xy.x() + dy * sun_xy.y()) / t.r),
                                      0.0f, 1.0f);
      Eigen::Vector3f crown = Eigen::Vector3f(0.034f, 0.054f, 0.027f) * t.tint * (0.6f + 0.8f * sunlit);
      crown *= 1.0f + 0.9f * Fbm(x, y, fp, 0.8, 4, 0.8f, t.hash + 3u);
      col = Mix(col, crown, cov);
    }
  }
  return col.cwiseMax(0.0f).cwiseMin(1.0f);
}

Scene::Scene(SceneKind kind, uint64_t seed) : impl_(new Impl(kind, seed)) {}
Scene::~Scene() = default;
Scene::Scene(const Scene& other) : impl_(new Impl(*other.impl_)) {}
Scene& Scene::operator=(const Scene& other) {
  impl_.reset(new Impl(*other.impl_));
  return *this;
}

SceneKind Scene::kind() const { return impl_->kind; }
uint64_t Scene::seed() const { return impl_->seed; }
double Scene::GroundHeight(double x, double y) const { return impl_->Height(x, y, nullptr, nullptr); }
double Scene::SurfaceHeight(double x, double y) const { return impl_->Surface(x, y, nullptr); }
Eigen::Vector3f Scene::Albedo(double x, double y, double footprint_m) const {
  thread_local Features features;
  const double fp = std::max(footprint_m, kMinFootprintM);
  impl_->Gather(x, x, y, y, fp, false, &features);
  return impl_->Shade(x, y, fp, features);
}

void Scene::AlbedoBatch(const double* x, const double* y, const double* footprint_m, size_t n,
                        Eigen::Vector3f* out) const {
  if (n == 0) return;
  double xmin = x[0], xmax = x[0], ymin = y[0], ymax = y[0], fp_max = kMinFootprintM;
  for (size_t i = 0; i < n; ++i) {
    xmin = std::min(xmin, x[i]);
    xmax = std::max(xmax, x[i]);
    ymin = std::min(ymin, y[i]);
    ymax = std::max(ymax, y[i]);
    fp_max = std::max(fp_max, footprint_m[i]);
  }
  thread_local Features features;
  impl_->Gather(xmin, xmax, ymin, ymax, fp_max, false, &features);
  for (size_t i = 0; i < n; ++i) out[i] = impl_->Shade(x[i], y[i], std::max(footprint_m[i], kMinFootprintM), features);
}
double Scene::CropHeight(double x, double y) const { return impl_->Crop(x, y); }
double Scene::FieldAzimuthRad() const { return impl_->field_az; }

bool Scene::IntersectGround(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_t,
                            double* t_out) const {
  if (!(dir.z() < -1e-9 * dir.norm())) return false;
  double t = (origin.z() - GroundHeight(origin.x(), origin.y())) / -dir.z();
  if (!(t > 0)) return false;
  for (int it = 0; it < 50; ++it) {
    const Eigen::Vector3d p = origin + t * dir;
    double gx, gy;
    const double g = p.z() - impl_->Height(p.x(), p.y(), &gx, &gy);
    const double dg = dir.z() - gx * dir.x() - gy * dir.y();
    if (!(dg < 0)) return false;  // grazing the slope
    const double step = -g / dg;
    t += step;
    if (std::abs(step) < 1e-10 * (1.0 + t)) {
      if (!(t > 0 && t <= max_t)) return false;
      *t_out = t;
      return true;
    }
  }
  return false;
}

}  // namespace sim
}  // namespace orthofuse

namespace orthofuse {
namespace sim {

bool Scene::IntersectSurface(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, double max_t, double* t,
                             SurfaceType* type) const {
  const double len = dir.norm();
  if (!(len > 0)) return false;
  const Eigen::Vector3d d = dir / len;
  double t_ground;
  // The ground hit may lie beyond max_t while a crown is nearer: search far.
  if (!IntersectGround(origin, d, std::max(max_t * len, 0.0) + 1e3, &t_ground)) return false;
  double t_unit;
  if (!impl_->RaySurface(origin, d, max_t * len, t_ground, &t_unit, type)) return false;
  *t = t_unit / len;
  return true;
}

}  // namespace sim
}  // namespace orthofuse
