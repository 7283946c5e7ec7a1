#include "orthofuse/ortho/ortho_terrain.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "orthofuse/io/geotiff.h"
#include "orthofuse/ortho/map_projection.h"
#include "orthofuse/ortho/parallel.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace ortho {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

double MedianOf(std::vector<double>* v) {
  if (v->empty()) return kNan;
  const size_t mid = v->size() / 2;
  std::nth_element(v->begin(), v->begin() + mid, v->end());
  double m = (*v)[mid];
  if (v->size() % 2 == 0) m = 0.5 * (m + *std::max_element(v->begin(), v->begin() + mid));
  return m;
}

// Separable convolution with exp(-d^2 / 2 sigma^2) (peak 1, not normalised).
std::vector<double> Gaussian(const std::vector<double>& in, int cols, int rows, double sigma_cells) {
  const int radius = std::max(1, static_cast<int>(std::ceil(3.0 * sigma_cells)));
  std::vector<double> k(2 * radius + 1);
  for (int i = -radius; i <= radius; ++i)
    k[i + radius] = std::exp(-0.5 * i * i / (sigma_cells * sigma_cells));
  std::vector<double> tmp(in.size(), 0.0), out(in.size(), 0.0);
#pragma omp parallel for schedule(static)
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      double s = 0;
      for (int i = std::max(-radius, -c); i <= std::min(radius, cols - 1 - c); ++i) {
        s += k[i + radius] * in[static_cast<size_t>(r) * cols + c + i];
      }
      tmp[static_cast<size_t>(r) * cols + c] = s;
    }
  }
#pragma omp parallel for schedule(static)
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      double s = 0;
      for (int i = std::max(-radius, -r); i <= std::min(radius, rows - 1 - r); ++i) {
        s += k[i + radius] * tmp[static_cast<size_t>(r + i) * cols + c];
      }
      out[static_cast<size_t>(r) * cols + c] = s;
    }
  }
  return out;
}

}  // namespace

std::string TerrainFusionOptions::Validate() const {
  std::ostringstream e;
  if (!(cell_m >= 0) || !std::isfinite(cell_m))
    e << "cell_m must be >= 0 (0 = the DTM's cell)";
  else if (!(max_residual_m > 0) || !std::isfinite(max_residual_m))
    e << "max_residual_m must be > 0";
  else if (min_points_per_cell < 1)
    e << "min_points_per_cell must be >= 1";
  else if (!(smoothing_sigma_m > 0) || !std::isfinite(smoothing_sigma_m))
    e << "smoothing_sigma_m must be > 0";
  else if (!(prior_weight > 0) || !std::isfinite(prior_weight))
    e << "prior_weight must be > 0";
  return e.str();
}

terrain::Terrain FuseTerrainWithPoints(const terrain::Terrain& dtm,
                                       const std::vector<Eigen::Vector3d>& points_in_world,
                                       const TerrainFusionOptions& options, TerrainFusionReport* report_out) {
  if (std::string e = options.Validate(); !e.empty()) throw OptionsError("TerrainFusionOptions: " + e);
  if (dtm.empty() || dtm.NumValidCells() == 0) throw OptionsError("FuseTerrainWithPoints: empty DTM");
  TerrainFusionReport report;
  report.points_in = points_in_world.size();
  const terrain::GridGeometry g =
      options.cell_m > 0 ? terrain::GridGeometry::Covering(dtm.geometry().Extent(), options.cell_m)
                         : dtm.geometry();
  std::vector<float> base(g.NumCells());
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.cols; ++c)
      base[g.Index(c, r)] = static_cast<float>(dtm.Height(g.CellX(c), g.CellY(r)));
  }

  // Residuals, global offset, gate.
  std::vector<Eigen::Vector3d> pts;
  std::vector<double> res;
  for (const Eigen::Vector3d& p : points_in_world) {
    if (!p.allFinite()) continue;
    const double h = dtm.Height(p.x(), p.y());
    if (!std::isfinite(h)) continue;
    pts.push_back(p);
    res.push_back(p.z() - h);
  }
  report.points_on_dtm = pts.size();
  std::vector<double> tmp = res;
  const double m0 = MedianOf(&tmp);
  std::vector<std::vector<double>> cell_res(g.NumCells());
  std::vector<size_t> kept;
  for (size_t k = 0; k < pts.size(); ++k) {
    if (!(std::abs(res[k] - m0) <= options.max_residual_m)) continue;
    int c, r;
    if (!g.CellOf(pts[k].x(), pts[k].y(), &c, &r)) continue;
    cell_res[g.Index(c, r)].push_back(res[k]);
    kept.push_back(k);
  }
  report.points_kept = kept.size();
  if (kept.empty()) {
    if (report_out) *report_out = report;
    return terrain::Terrain(g, base);
  }
  report.global_offset_m = m0;

  // Per-cell medians and the normalised convolution.
  std::vector<double> wc(g.NumCells(), 0.0), w(g.NumCells(), 0.0);
  for (size_t j = 0; j < g.NumCells(); ++j) {
    if (static_cast<int>(cell_res[j].size()) < options.min_points_per_cell) continue;
    const double n = static_cast<double>(cell_res[j].size());
    const double cj = MedianOf(&cell_res[j]);
    w[j] = n;
    wc[j] = n * (cj - m0);
    ++report.cells_with_points;
  }
  const double sigma_cells = options.smoothing_sigma_m / g.cell_m;
  const std::vector<double> gwc = Gaussian(wc, g.cols, g.rows, sigma_cells);
  const std::vector<double> gw = Gaussian(w, g.cols, g.rows, sigma_cells);
  std::vector<float> fused(g.NumCells());
  for (size_t j = 0; j < g.NumCells(); ++j) {
    fused[j] = std::isnan(base[j])
                   ? base[j]
                   : static_cast<float>(base[j] + m0 + gwc[j] / (gw[j] + options.prior_weight));
  }
  terrain::Terrain out(g, std::move(fused));

  double before = 0, after = 0;
  size_t n_after = 0;
  for (size_t k : kept) {
    before += res[k] * res[k];
    const double h = out.Height(pts[k].x(), pts[k].y());
    if (std::isfinite(h)) {
      after += (pts[k].z() - h) * (pts[k].z() - h);
      ++n_after;
    }
  }
  report.rms_residual_before_m = std::sqrt(before / kept.size());
  report.rms_residual_after_m = n_after ? std::sqrt(after / n_after) : kNan;
  if (report_out) *report_out = report;
  return out;
}

terrain::Terrain TerrainFromDtmGeoTiff(const std::string& path, const LocalFrame& frame, double cell_m) {
  const io::GeoTiffRaster r = io::ReadGeoTiff(path);
  if (r.type != io::SampleType::kFloat32 || r.bands != 1) {
    throw InputError(path, 0, "a DTM must be a single-band float32 raster");
  }
  std::unique_ptr<MapProjection> proj;
  try {
    proj = std::make_unique<MapProjection>(frame, r.geo.epsg);
  } catch (const OptionsError& e) {
    throw InputError(path, 0, std::string("unsupported CRS: ") + e.what());
  }
  if (!(cell_m >= 0) || !std::isfinite(cell_m))
    throw OptionsError("TerrainFromDtmGeoTiff: cell_m must be >= 0");
  const double cell = cell_m > 0 ? cell_m : r.geo.pixel_size_m;
  // World bounds of the raster (its outline, mapped).
  terrain::Bounds2d b{std::numeric_limits<double>::max(), std::numeric_limits<double>::max(),
                      std::numeric_limits<double>::lowest(), std::numeric_limits<double>::lowest()};
  const double e0 = r.geo.x_min_m, e1 = r.geo.x_min_m + r.width * r.geo.pixel_size_m;
  const double n1 = r.geo.y_max_m, n0 = r.geo.y_max_m - r.height * r.geo.pixel_size_m;
  for (int k = 0; k <= 8; ++k) {
    const double f = k / 8.0;
    for (const Eigen::Vector2d& en :
         {Eigen::Vector2d(e0 + f * (e1 - e0), n0), Eigen::Vector2d(e0 + f * (e1 - e0), n1),
          Eigen::Vector2d(e0, n0 + f * (n1 - n0)), Eigen::Vector2d(e1, n0 + f * (n1 - n0))}) {
      const Eigen::Vector3d p = proj->MapToWorld(en, 0.0);
      b.x_min_m = std::min(b.x_min_m, p.x());
      b.y_min_m = std::min(b.y_min_m, p.y());
      b.x_max_m = std::max(b.x_max_m, p.x());
      b.y_max_m = std::max(b.y_max_m, p.y());
    }
  }
  const terrain::GridGeometry g = terrain::GridGeometry::Covering(b, cell);
  if (g.NumCells() > 400000000ULL) throw InputError(path, 0, "DTM too large for the requested cell size");
  std::vector<float> heights(g.NumCells(), std::numeric_limits<float>::quiet_NaN());
  auto valid = [&](int c, int rr) {
    const float v = r.FloatAt(c, rr);
    return std::isfinite(v) && !(r.nodata && v == static_cast<float>(*r.nodata));
  };
  internal::ParallelFor(g.rows, 0, 8, [&](long row) {
    for (int col = 0; col < g.cols; ++col) {
      const Eigen::Vector3d p(g.CellX(col), g.CellY(row), 0.0);
      const Eigen::Vector2d en = proj->WorldToMap(p);
      const double u = (en.x() - r.geo.x_min_m) / r.geo.pixel_size_m - 0.5;
      const double v = (r.geo.y_max_m - en.y()) / r.geo.pixel_size_m - 0.5;
      if (!(u >= -0.5 && v >= -0.5 && u <= r.width - 0.5 && v <= r.height - 0.5)) continue;
      const int c0 = std::clamp(static_cast<int>(std::floor(u)), 0, std::max(0, r.width - 2));
      const int r0 = std::clamp(static_cast<int>(std::floor(v)), 0, std::max(0, r.height - 2));
      const double fx = std::clamp(u - c0, 0.0, 1.0), fy = std::clamp(v - r0, 0.0, 1.0);
      double sum = 0, wsum = 0;
      for (int dy = 0; dy <= 1; ++dy) {
        for (int dx = 0; dx <= 1; ++dx) {
          const int cc = std::min(c0 + dx, r.width - 1), rr = std::min(r0 + dy, r.height - 1);
          if (!valid(cc, rr)) continue;
          const double wgt = (dx ? fx : 1 - fx) * (dy ? fy : 1 - fy);
          sum += wgt * r.FloatAt(cc, rr);
          wsum += wgt;
        }
      }
      if (wsum < 1e-9) continue;
      const double h_ellipsoid = sum / wsum;
      GeodeticPoint gp = frame.ToGeodetic(p);
      gp.height_m = h_ellipsoid;
      heights[g.Index(col, row)] = static_cast<float>(frame.ToEnu(gp).z());
    }
  });
  terrain::Terrain t(g, std::move(heights));
  if (t.NumValidCells() == 0) throw InputError(path, 0, "the DTM has no valid height");
  return t;
}

terrain::Terrain RadarTerrainFromCameraPoses(const Flight& flight, const std::vector<Rigid3d>& world_from_cam,
                                             const terrain::RadarTerrainOptions& options, double max_gap_s,
                                             terrain::RadarTerrainReport* report) {
  if (!flight.radar) throw OptionsError("RadarTerrainFromCameraPoses: the flight has no radar0");
  if (world_from_cam.size() != flight.cam.frames.size()) {
    throw OptionsError("RadarTerrainFromCameraPoses: " + std::to_string(world_from_cam.size()) +
                       " poses for " + std::to_string(flight.cam.frames.size()) + " frames");
  }
  const Rigid3d cam_from_body = flight.cam.body_from_cam.Inverse();
  std::vector<std::pair<int64_t, Rigid3d>> body;  // (t_ns, world_from_body), time order
  for (size_t i = 0; i < world_from_cam.size(); ++i) {
    const Rigid3d& p = world_from_cam[i];
    if (!p.translation.allFinite() || !p.rotation.coeffs().allFinite()) continue;
    body.emplace_back(flight.cam.frames[i].t_ns, p * cam_from_body);
  }
  std::sort(body.begin(), body.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  const int64_t max_gap_ns = static_cast<int64_t>(max_gap_s * 1e9);
  // Bracketing frame of each kept scan.
  const RadarSensor& in = *flight.radar;
  RadarSensor radar = in;
  radar.points.clear();
  radar.scans.clear();
  for (const RadarScan& s : in.scans) {
    auto it = std::upper_bound(body.begin(), body.end(), s.t_ns,
                               [](int64_t t, const auto& b) { return t < b.first; });
    if (it == body.begin() || it == body.end()) continue;
    const auto& a = *(it - 1);
    if (it->first - a.first > max_gap_ns) continue;
    if (s.end > in.points.size() || s.begin > s.end) continue;
    RadarScan out = s;
    out.begin = static_cast<uint32_t>(radar.points.size());
    radar.points.insert(radar.points.end(), in.points.begin() + s.begin, in.points.begin() + s.end);
    out.end = static_cast<uint32_t>(radar.points.size());
    radar.scans.push_back(out);
  }
  if (radar.scans.size() < 10) {
    throw OptionsError("RadarTerrainFromCameraPoses: only " + std::to_string(radar.scans.size()) +
                       " radar scans lie between frames with poses (need 10)");
  }
  auto pose_at = [&body](int64_t t) {
    auto it =
        std::upper_bound(body.begin(), body.end(), t, [](int64_t tt, const auto& b) { return tt < b.first; });
    if (it == body.begin()) return body.front().second;
    if (it == body.end()) return body.back().second;
    const auto& a = *(it - 1);
    const double alpha = static_cast<double>(t - a.first) / static_cast<double>(it->first - a.first);
    return Interpolate(a.second, it->second, alpha);
  };
  return terrain::BuildRadarTerrain(radar, pose_at, options, report);
}

}  // namespace ortho
}  // namespace orthofuse
