// Fixture of the SfM tests on REAL matches: a small simulated flight
// (sim::Simulate) whose frames are rendered (sim::RenderFrame), features
// extracted (feature::ExtractFeaturesBatch), pairs selected and matched with
// the prior-guided matcher and verified (matching::SelectPairs, MatchFlight),
// the GNSS/IMU priors fused (fusion::FuseFlight) and the radar DTM built from
// the fused trajectory (terrain::BuildRadarTerrain): the chain `orthofuse
// match` runs, in memory. Nothing is taken from the truth except for the
// evaluation.
//
//   testing::RenderedSceneOptions o;  o.sim.seed = 3;
//   testing::RenderedScene s = testing::MakeRenderedScene(o);
//   Reconstruction rec = s.MakeReconstruction();
//   IncrementalMapper(options, s.terrain).Run(s.matches, &rec);
#pragma once

#include <memory>
#include <vector>

#include "orthofuse/feature/extractor.h"
#include "orthofuse/fusion/types.h"
#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/matching/match_flight.h"
#include "orthofuse/sfm/reconstruction.h"
#include "orthofuse/sfm/terrain_prior.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace sfm {
namespace testing {

struct RenderedSceneOptions {
  // Road scene, 2 strips of 16 frames, 640 x 360 (fx = 477 px: GSD ~10.5 cm
  // at 50 m AGL, 3x the 1080p flight's), RTK with a 4 s float stretch in
  // strip 0 and a 2 s dropout in strip 1 (the 84-frame flight's 12 s / 3 s
  // would cover most of these 12.8 s strips). 2 x 12 frames were tried
  // first: too weak a block to beat the priors' rotation on every seed.
  sim::SimOptions sim;
  feature::ExtractorOptions features;  // ORB, 1500 per frame
  matching::PairSelectionOptions pairs;
  matching::MatchFlightOptions matching;  // guided blocks of 40 px (120 px x 640 / 1920)
  RenderedSceneOptions();
};

struct RenderedScene {
  sim::SimulatedFlight sim;
  std::unique_ptr<LocalFrame> frame;
  std::vector<feature::FeatureSet> features;
  std::vector<matching::ImagePair> pairs;
  std::vector<matching::PairMatches> matches;
  matching::MatchFlightStats match_stats;
  std::vector<fusion::PoseWithCovariance> camera_priors;  // EKF, world_from_cam
  std::shared_ptr<terrain::Terrain> dtm;                  // radar DTM (fused trajectory)
  TerrainHeightFn terrain;                                // dtm->Height

  // A fresh Reconstruction: images at the EKF priors with GNSS priors.
  Reconstruction MakeReconstruction() const;
};

RenderedScene MakeRenderedScene(const RenderedSceneOptions& options);

}  // namespace testing
}  // namespace sfm
}  // namespace orthofuse
