#include "orthofuse/terrain/dtm_geotiff.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "orthofuse/util/error.h"

namespace orthofuse {
namespace terrain {
namespace {

constexpr int kLatticeStepPx = 16;
constexpr double kHeightStepM = 100.0;  // finite difference for the d/dh terms

// Exact UTM -> ENU quantities at one lattice node: the ENU point of the UTM
// position at ellipsoidal height h_ref and its derivative along h.
struct Node {
  Eigen::Vector3d p_ref;  // world point at h_ref
  Eigen::Vector3d dp_dh;  // world displacement per metre of ellipsoidal height
};

}  // namespace

std::string DtmExportOptions::Validate() const {
  if (!(pixel_m >= 0) || !std::isfinite(pixel_m)) return "pixel_m must be >= 0";
  if (!std::isfinite(nodata)) return "nodata must be finite";
  if (std::string e = tiff.Validate(); !e.empty()) return "tiff." + e;
  return "";
}

UtmDtm ResampleToUtm(const Terrain& terrain, const LocalFrame& frame, double pixel_m) {
  if (terrain.empty()) throw OptionsError("ResampleToUtm: the terrain has no grid");
  if (!(pixel_m > 0) || !std::isfinite(pixel_m)) throw OptionsError("ResampleToUtm: pixel_m must be > 0");
  const double h_ref_world =
      terrain.NumValidCells() > 0 ? 0.5 * (terrain.min_height_m() + terrain.max_height_m()) : 0.0;
  const double h_ref = frame.origin().height_m + h_ref_world;  // ellipsoidal

  // UTM bounding box of the terrain's extent (edges sampled: they map to
  // slightly curved lines).
  const Bounds2d extent = terrain.geometry().Extent();
  double e_min = std::numeric_limits<double>::infinity(), n_min = e_min, e_max = -e_min, n_max = -e_min;
  constexpr int kEdgeSamples = 32;
  for (int i = 0; i <= kEdgeSamples; ++i) {
    const double a = static_cast<double>(i) / kEdgeSamples;
    const double x = extent.x_min_m + a * (extent.x_max_m - extent.x_min_m);
    const double y = extent.y_min_m + a * (extent.y_max_m - extent.y_min_m);
    const Eigen::Vector2d pts[4] = {
        {x, extent.y_min_m}, {x, extent.y_max_m}, {extent.x_min_m, y}, {extent.x_max_m, y}};
    for (const Eigen::Vector2d& p : pts) {
      const Eigen::Vector3d utm = frame.EnuToUtm({p.x(), p.y(), h_ref_world});
      e_min = std::min(e_min, utm.x());
      e_max = std::max(e_max, utm.x());
      n_min = std::min(n_min, utm.y());
      n_max = std::max(n_max, utm.y());
    }
  }
  UtmDtm out;
  out.geo.epsg = frame.utm_zone().Epsg();
  out.geo.pixel_size_m = pixel_m;
  out.geo.x_min_m = std::floor(e_min / pixel_m) * pixel_m;
  out.geo.y_max_m = std::ceil(n_max / pixel_m) * pixel_m;
  out.width = std::max(1, static_cast<int>(std::ceil((e_max - out.geo.x_min_m) / pixel_m - 1e-9)));
  out.height = std::max(1, static_cast<int>(std::ceil((out.geo.y_max_m - n_min) / pixel_m - 1e-9)));
  out.heights_m.assign(static_cast<size_t>(out.width) * out.height, std::numeric_limits<float>::quiet_NaN());

  // Exact map on the lattice.
  const int lattice_cols = out.width / kLatticeStepPx + 2, lattice_rows = out.height / kLatticeStepPx + 2;
  std::vector<Node> lattice(static_cast<size_t>(lattice_cols) * lattice_rows);
#pragma omp parallel for schedule(static)
  for (int j = 0; j < lattice_rows; ++j) {
    for (int i = 0; i < lattice_cols; ++i) {
      const double e = out.geo.CenterX(i * kLatticeStepPx), n = out.geo.CenterY(j * kLatticeStepPx);
      Node& node = lattice[static_cast<size_t>(j) * lattice_cols + i];
      node.p_ref = frame.UtmToEnu({e, n, h_ref});
      node.dp_dh = (frame.UtmToEnu({e, n, h_ref + kHeightStepM}) - node.p_ref) / kHeightStepM;
    }
  }

  // Per pixel: the terrain point on the vertical of the pixel centre is at
  // ellipsoidal height h with p(h) = p_ref + (h - h_ref) dp_dh and
  // p(h).z = Height(p(h).x, p(h).y); two fixed-point steps from h_ref
  // converge (|d xy / dh| ~ distance / R ~ 1e-4).
#pragma omp parallel for schedule(dynamic, 4)
  for (int row = 0; row < out.height; ++row) {
    const int j = row / kLatticeStepPx;
    const double fy = static_cast<double>(row - j * kLatticeStepPx) / kLatticeStepPx;
    for (int col = 0; col < out.width; ++col) {
      const int i = col / kLatticeStepPx;
      const double fx = static_cast<double>(col - i * kLatticeStepPx) / kLatticeStepPx;
      const Node& n00 = lattice[static_cast<size_t>(j) * lattice_cols + i];
      const Node& n10 = lattice[static_cast<size_t>(j) * lattice_cols + i + 1];
      const Node& n01 = lattice[static_cast<size_t>(j + 1) * lattice_cols + i];
      const Node& n11 = lattice[static_cast<size_t>(j + 1) * lattice_cols + i + 1];
      const double w00 = (1 - fx) * (1 - fy), w10 = fx * (1 - fy), w01 = (1 - fx) * fy, w11 = fx * fy;
      const Eigen::Vector3d p_ref = w00 * n00.p_ref + w10 * n10.p_ref + w01 * n01.p_ref + w11 * n11.p_ref;
      const Eigen::Vector3d dp_dh = w00 * n00.dp_dh + w10 * n10.dp_dh + w01 * n01.dp_dh + w11 * n11.dp_dh;
      double h = h_ref;
      bool valid = true;
      for (int it = 0; it < 2 && valid; ++it) {
        const Eigen::Vector3d p = p_ref + (h - h_ref) * dp_dh;
        const double z = terrain.Height(p.x(), p.y());
        valid = std::isfinite(z);
        h = h_ref + (z - p_ref.z()) / dp_dh.z();
      }
      if (valid) out.heights_m[static_cast<size_t>(row) * out.width + col] = static_cast<float>(h);
    }
  }
  return out;
}

void WriteDtmGeoTiff(const std::string& path, const Terrain& terrain, const LocalFrame& frame,
                     const DtmExportOptions& options) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("DtmExportOptions: " + e);
  const double pixel_m = options.pixel_m > 0 ? options.pixel_m : terrain.geometry().cell_m;
  const UtmDtm dtm = ResampleToUtm(terrain, frame, pixel_m);
  io::WriteGeoTiff(path, io::RasterView::Float32(dtm.width, dtm.height, dtm.heights_m.data()), dtm.geo,
                   options.nodata, options.tiff);
}

}  // namespace terrain
}  // namespace orthofuse
