#include "sfm/rendered_scene.h"

#include <cmath>
#include <optional>

#include "orthofuse/fusion/fusion.h"
#include "orthofuse/sfm/sensor_priors.h"
#include "orthofuse/terrain/radar_terrain.h"

namespace orthofuse {
namespace sfm {
namespace testing {

RenderedSceneOptions::RenderedSceneOptions() {
  sim.scene = sim::SceneKind::kRoad;
  sim.num_frames = 32;
  sim.frames_per_strip = 16;
  sim.width = 640;
  sim.height = 360;
  sim.rtk_float_s = 4.0;
  sim.gnss_dropout_s = 2.0;
  features.max_features = 1500;
  // The guided matcher's blocks (120 px at 1920 px, homogenised to 4 matches
  // each) scaled with the width like the focal length: the same number of
  // blocks per frame, so the same spread and count of matches.
  matching.matcher.guided.block_px = 40;
}

RenderedScene MakeRenderedScene(const RenderedSceneOptions& options) {
  RenderedScene s;
  s.sim = sim::Simulate(options.sim);
  const Flight& flight = s.sim.flight;
  s.frame = std::make_unique<LocalFrame>(flight.Origin());

  fusion::FusionReport report;
  const fusion::FusedTrajectory traj = fusion::FuseFlight(flight, *s.frame, fusion::FusionOptions(), &report);
  s.camera_priors = fusion::CameraPriors(flight, traj);

  // The radar DTM as `orthofuse match` builds it.
  s.dtm = std::make_shared<terrain::Terrain>();
  if (flight.radar) {
    terrain::RadarTerrainOptions topt;
    topt.grid.ground_max_window_m = 24.0;
    terrain::RadarTerrainReport treport;
    *s.dtm = terrain::BuildRadarTerrain(
        *flight.radar,
        [&](int64_t t) -> std::optional<Rigid3d> {
          if (!traj.Covers(t)) return std::nullopt;
          return traj.WorldFromBody(t);
        },
        topt, &treport);
  }
  const terrain::Terrain* dtm = s.dtm.get();
  if (!dtm->empty()) s.terrain = [dtm](double x, double y) { return dtm->Height(x, y); };
  const double fallback_m = dtm->empty() ? s.camera_priors[0].world_from_x.translation.z() - options.sim.agl_m
                                         : 0.5 * (dtm->min_height_m() + dtm->max_height_m());
  const matching::Ground ground{dtm->empty() ? nullptr : dtm, fallback_m};

  std::vector<matching::CameraPrior> priors(s.camera_priors.size());
  for (size_t i = 0; i < priors.size(); ++i) {
    priors[i].world_from_cam = s.camera_priors[i].world_from_x;
    priors[i].covariance = s.camera_priors[i].covariance;
  }
  s.features = feature::ExtractFeaturesBatch(
      priors.size(), options.sim.width, options.sim.height,
      [&s](size_t i) { return sim::RenderFrame(s.sim, i); }, {}, options.features);
  s.pairs = matching::SelectPairs(priors, flight.cam.model, ground, options.pairs);
  s.matches = matching::MatchFlight(s.features, priors, flight.cam.model, ground, s.pairs, options.matching,
                                    &s.match_stats);
  return s;
}

Reconstruction RenderedScene::MakeReconstruction() const {
  const std::vector<ImagePrior> priors = MakeImagePriors(sim.flight, *frame, camera_priors, {});
  return sfm::MakeReconstruction(sim.flight, features, priors);
}

}  // namespace testing
}  // namespace sfm
}  // namespace orthofuse
