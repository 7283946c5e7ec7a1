#include "sfm/sfm_test_scene.h"

#include <Eigen/Geometry>
#include <cmath>

#include "orthofuse/fusion/fusion.h"
#include "orthofuse/sfm/sensor_priors.h"

namespace orthofuse {
namespace sfm {
namespace testing {

SfmScene MakeSfmScene(const SfmSceneOptions& options) {
  SfmScene s;
  s.sim = sim::Simulate(options.sim);
  s.frame = std::make_unique<LocalFrame>(s.sim.flight.Origin());
  const sim::Scene* scene = s.sim.scene.get();
  s.obs = SynthesizeObservations(
      s.sim.flight.cam.model, s.sim.truth.world_from_cam,
      [scene](double x, double y) { return scene->GroundHeight(x, y); }, options.observations);
  fusion::FusionOptions fo;
  fusion::FusionReport report;
  const fusion::FusedTrajectory traj = fusion::FuseFlight(s.sim.flight, *s.frame, fo, &report);
  s.camera_priors = fusion::CameraPriors(s.sim.flight, traj);
  const sim::Truth* truth = &s.sim.truth;
  s.terrain = [truth](double x, double y) { return truth->GridHeightAt(x, y); };
  return s;
}

Reconstruction SfmScene::MakeReconstruction() const {
  const std::vector<ImagePrior> priors = MakeImagePriors(sim.flight, *frame, camera_priors, {});
  return sfm::MakeReconstruction(sim.flight, obs.features, priors);
}

namespace {
void Accumulate(const Rigid3d& est, const Rigid3d& truth, PoseErrors* e, double* sp, double* sr) {
  const double dp = (est.translation - truth.translation).norm();
  const double dr = RotationDistanceRad(est.rotation, truth.rotation) * 180.0 / M_PI;
  *sp += dp * dp;
  *sr += dr * dr;
  e->max_position_m = std::max(e->max_position_m, dp);
  e->max_rotation_deg = std::max(e->max_rotation_deg, dr);
  ++e->n;
}
void Finish(double sp, double sr, PoseErrors* e) {
  if (e->n == 0) return;
  e->position_rmse_m = std::sqrt(sp / e->n);
  e->rotation_rmse_deg = std::sqrt(sr / e->n);
}
}  // namespace

PoseErrors ComputePoseErrors(const Reconstruction& rec, const std::vector<Rigid3d>& truth) {
  PoseErrors e;
  double sp = 0, sr = 0;
  for (const Image& im : rec.images()) {
    if (im.registered) Accumulate(im.world_from_cam(), truth[im.image_id], &e, &sp, &sr);
  }
  Finish(sp, sr, &e);
  return e;
}

PoseErrors ComputePoseErrors(const std::vector<Rigid3d>& poses, const std::vector<Rigid3d>& truth) {
  PoseErrors e;
  double sp = 0, sr = 0;
  for (size_t i = 0; i < poses.size(); ++i) Accumulate(poses[i], truth[i], &e, &sp, &sr);
  Finish(sp, sr, &e);
  return e;
}

double AlignedPositionRmse(const Reconstruction& rec, const std::vector<Rigid3d>& truth) {
  std::vector<image_t> ids = rec.RegisteredImageIds();
  Eigen::Matrix3Xd src(3, ids.size()), dst(3, ids.size());
  for (size_t i = 0; i < ids.size(); ++i) {
    src.col(i) = rec.image(ids[i]).ProjectionCenter();
    dst.col(i) = truth[ids[i]].translation;
  }
  const Eigen::Matrix4d T = Eigen::umeyama(src, dst, true);
  double s = 0;
  for (size_t i = 0; i < ids.size(); ++i) {
    const Eigen::Vector3d p = T.topLeftCorner<3, 3>() * src.col(i) + T.topRightCorner<3, 1>();
    s += (p - dst.col(i)).squaredNorm();
  }
  return ids.empty() ? 0.0 : std::sqrt(s / ids.size());
}

}  // namespace testing
}  // namespace sfm
}  // namespace orthofuse
