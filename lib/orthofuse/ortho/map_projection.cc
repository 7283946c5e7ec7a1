#include "orthofuse/ortho/map_projection.h"

#include <cmath>
#include <mutex>
#include <string>

#include "orthofuse/util/error.h"

#ifdef ORTHOFUSE_HAVE_PROJ
#include <proj.h>
#endif

namespace orthofuse {
namespace ortho {

// PROJ objects are not thread-safe: one context per projection, calls under a mutex.
struct MapProjection::Proj {
#ifdef ORTHOFUSE_HAVE_PROJ
  PJ_CONTEXT* ctx = nullptr;
  PJ* fwd = nullptr;  // (lon, lat, h) WGS84 -> (E, N), normalised axis order
  std::mutex mutex;
  ~Proj() {
    if (fwd) proj_destroy(fwd);
    if (ctx) proj_context_destroy(ctx);
  }
#endif
};

namespace {

bool IsUtmEpsg(int epsg, UtmZone* zone) {
  if (epsg >= 32601 && epsg <= 32660) {
    *zone = {epsg - 32600, true};
    return true;
  }
  if (epsg >= 32701 && epsg <= 32760) {
    *zone = {epsg - 32700, false};
    return true;
  }
  return false;
}

std::string UtmName(const UtmZone& z) {
  return "WGS 84 / UTM zone " + std::to_string(z.zone) + (z.north ? "N" : "S");
}

}  // namespace

MapProjection::MapProjection(const LocalFrame& frame, int epsg) : frame_(frame) {
  if (epsg == 0) epsg = frame.utm_zone().Epsg();
  epsg_ = epsg;
  if (IsUtmEpsg(epsg, &utm_)) {
    name_ = UtmName(utm_);
    try {
      WorldToMap(Eigen::Vector3d::Zero());
    } catch (const std::exception& e) {
      throw OptionsError("epsg " + std::to_string(epsg) + " (" + name_ +
                         ") cannot map the flight origin: " + e.what());
    }
    return;
  }
#ifdef ORTHOFUSE_HAVE_PROJ
  auto p = std::make_shared<Proj>();
  p->ctx = proj_context_create();
  proj_context_set_enable_network(p->ctx, 0);
  proj_log_level(p->ctx, PJ_LOG_NONE);
  const std::string code = "EPSG:" + std::to_string(epsg);
  PJ* crs = proj_create(p->ctx, code.c_str());
  if (!crs) throw OptionsError("epsg " + std::to_string(epsg) + " is not a CRS known to PROJ");
  const PJ_TYPE type = proj_get_type(crs);
  const char* crs_name = proj_get_name(crs);
  name_ = crs_name ? crs_name : code;
  bool metres = false;
  if (PJ* cs = proj_crs_get_coordinate_system(p->ctx, crs)) {
    metres = proj_cs_get_axis_count(p->ctx, cs) >= 2;
    for (int i = 0; i < 2 && metres; ++i) {
      double factor = 0;
      proj_cs_get_axis_info(p->ctx, cs, i, nullptr, nullptr, nullptr, &factor, nullptr, nullptr, nullptr);
      metres = std::abs(factor - 1.0) < 1e-12;
    }
    proj_destroy(cs);
  }
  proj_destroy(crs);
  if (type != PJ_TYPE_PROJECTED_CRS) {
    throw OptionsError("epsg " + std::to_string(epsg) + " (" + name_ + ") is not a projected CRS");
  }
  if (!metres) throw OptionsError("epsg " + std::to_string(epsg) + " (" + name_ + ") does not use metres");
  PJ* raw = proj_create_crs_to_crs(p->ctx, "EPSG:4979", code.c_str(), nullptr);
  if (!raw) throw OptionsError("PROJ has no transformation from WGS 84 to epsg " + std::to_string(epsg));
  p->fwd = proj_normalize_for_visualization(p->ctx, raw);
  proj_destroy(raw);
  if (!p->fwd) throw OptionsError("PROJ cannot normalise the transformation to epsg " + std::to_string(epsg));
  proj_ = p;
  const Eigen::Vector2d en = WorldToMap(Eigen::Vector3d::Zero());
  if (!en.allFinite()) {
    throw OptionsError("epsg " + std::to_string(epsg) + " (" + name_ + ") cannot map the flight origin");
  }
#else
  throw OptionsError("epsg " + std::to_string(epsg) +
                     ": only WGS 84 / UTM codes (326xx, 327xx) are supported in this build (no PROJ)");
#endif
}

MapProjection::~MapProjection() = default;
MapProjection::MapProjection(const MapProjection& other) = default;
MapProjection& MapProjection::operator=(const MapProjection& other) = default;

Eigen::Vector2d MapProjection::WorldToMap(const Eigen::Vector3d& p_in_world) const {
  const GeodeticPoint g = frame_.ToGeodetic(p_in_world);
  if (!proj_) return GeodeticToUtm(g.lat_deg, g.lon_deg, utm_);
#ifdef ORTHOFUSE_HAVE_PROJ
  std::lock_guard<std::mutex> lock(proj_->mutex);
  const PJ_COORD out = proj_trans(proj_->fwd, PJ_FWD, proj_coord(g.lon_deg, g.lat_deg, g.height_m, 0));
  return {out.xy.x, out.xy.y};
#else
  return {NAN, NAN};
#endif
}

Eigen::Vector3d MapProjection::MapToWorld(const Eigen::Vector2d& en, double world_z_m) const {
  GeodeticPoint g;
  if (!proj_) {
    UtmToGeodetic(en, utm_, &g.lat_deg, &g.lon_deg);
  } else {
#ifdef ORTHOFUSE_HAVE_PROJ
    std::lock_guard<std::mutex> lock(proj_->mutex);
    const PJ_COORD out = proj_trans(proj_->fwd, PJ_INV, proj_coord(en.x(), en.y(), 0, 0));
    g.lon_deg = out.lpz.lam;
    g.lat_deg = out.lpz.phi;
#endif
  }
  // World z grows with ellipsoidal height at the rate cos(angle between the
  // ellipsoid normals at the point and at the origin), 1 - 4e-8 at 1.7 km:
  // two Newton steps from h = 0 leave < 1e-12 m.
  g.height_m = 0;
  Eigen::Vector3d p = frame_.ToEnu(g);
  for (int it = 0; it < 2; ++it) {
    g.height_m += world_z_m - p.z();
    p = frame_.ToEnu(g);
  }
  return p;
}

TileWorldMap::TileWorldMap(const MapProjection& projection, const io::GeoTransform& geo, int col0, int row0,
                           int col1, int row1, double world_z_m)
    : col0_(col0), row0_(row0) {
  inv_w_ = col1 > col0 ? 1.0 / (col1 - col0) : 0.0;
  inv_h_ = row1 > row0 ? 1.0 / (row1 - row0) : 0.0;
  const int cols[4] = {col0, col1, col0, col1}, rows[4] = {row0, row0, row1, row1};
  for (int k = 0; k < 4; ++k) {
    const Eigen::Vector3d p = projection.MapToWorld({geo.CenterX(cols[k]), geo.CenterY(rows[k])}, world_z_m);
    x_[k] = p.x();
    y_[k] = p.y();
  }
}

}  // namespace ortho
}  // namespace orthofuse
