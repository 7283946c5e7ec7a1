// FuseFlightFrom: the fusion continued from a kept forward state over a
// window of samples gives, bit for bit, the states and nodes FuseFlight over
// all the samples gives on that window (fusion.h, "Restarting the fusion").
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <map>
#include <memory>

#include "orthofuse/fusion/fusion.h"
#include "orthofuse/fusion/windowed_fusion.h"
#include "orthofuse/sim/simulator.h"
#include "orthofuse/util/error.h"

namespace orthofuse {
namespace fusion {
namespace {

const sim::SimulatedFlight& Sim(sim::GnssMode gnss) {
  static std::map<int, std::unique_ptr<sim::SimulatedFlight>> cache;
  auto& slot = cache[static_cast<int>(gnss)];
  if (!slot) {
    sim::SimOptions o;
    o.scene = sim::SceneKind::kRoad;
    o.seed = 7;
    o.gnss = gnss;  // RTK: with a float stretch and a 3 s dropout
    o.radar = false;
    slot = std::make_unique<sim::SimulatedFlight>(sim::Simulate(o));
  }
  return *slot;
}

// The samples, fixes and frames of `f` up to t_end_ns; with `from_ns`, the
// IMU samples before it left out too (a stream's window).
Flight Crop(const Flight& f, int64_t t_end_ns, int64_t from_ns = std::numeric_limits<int64_t>::min()) {
  Flight c = f;
  c.imu.samples.clear();
  for (const ImuSample& s : f.imu.samples)
    if (s.t_ns >= from_ns && s.t_ns <= t_end_ns) c.imu.samples.push_back(s);
  c.gnss.samples.clear();
  for (const GnssSample& s : f.gnss.samples)
    if (s.t_ns <= t_end_ns) c.gnss.samples.push_back(s);
  c.cam.frames.clear();
  for (const CameraFrame& fr : f.cam.frames)
    if (fr.t_ns <= t_end_ns) c.cam.frames.push_back(fr);
  return c;
}

bool Same(const FusedTrajectory::Sample& a, const FusedTrajectory::Sample& b) {
  return a.t_ns == b.t_ns && a.world_from_body.coeffs() == b.world_from_body.coeffs() &&
         a.p_in_world == b.p_in_world && a.v_in_world == b.v_in_world;
}
bool Same(const FusedTrajectory::Node& a, const FusedTrajectory::Node& b) {
  return a.t_ns == b.t_ns && a.covariance_before == b.covariance_before &&
         a.covariance_after == b.covariance_after && a.velocity_sigma_mps == b.velocity_sigma_mps &&
         a.gyro_bias_radps == b.gyro_bias_radps && a.accel_bias_mps2 == b.accel_bias_mps2;
}

// Every sample and node of `window` equals the one of `full` at its time;
// the window starts at `start_ns` and ends with `full`.
void ExpectSameOnWindow(const FusedTrajectory& full, const FusedTrajectory& window, int64_t start_ns) {
  ASSERT_EQ(window.start_t_ns(), start_ns);
  ASSERT_EQ(window.end_t_ns(), full.end_t_ns());
  const auto& fs = full.samples();
  const auto& ws = window.samples();
  const size_t off = static_cast<size_t>(
      std::lower_bound(fs.begin(), fs.end(), start_ns, [](const auto& s, int64_t t) { return s.t_ns < t; }) -
      fs.begin());
  ASSERT_EQ(fs.size() - off, ws.size());
  size_t differ = 0;
  for (size_t i = 0; i < ws.size(); ++i) differ += !Same(fs[off + i], ws[i]);
  EXPECT_EQ(differ, 0u) << "of " << ws.size() << " samples";
  const auto& fn = full.nodes();
  const auto& wn = window.nodes();
  const size_t noff = static_cast<size_t>(
      std::lower_bound(fn.begin(), fn.end(), start_ns, [](const auto& s, int64_t t) { return s.t_ns < t; }) -
      fn.begin());
  ASSERT_EQ(fn.size() - noff, wn.size());
  size_t node_differ = 0;
  for (size_t i = 0; i < wn.size(); ++i) node_differ += !Same(fn[noff + i], wn[i]);
  EXPECT_EQ(node_differ, 0u) << "of " << wn.size() << " nodes";
}

// A state kept by a run over the first part of the flight continues over a
// longer part (with or without the samples before it) exactly as a run over
// all of it; and a state kept by a continuation continues again. Smoothed and
// online (forward only). The window spans the 3 s GNSS dropout.
void CheckRestart(const sim::SimulatedFlight& s, const Flight& flight, const FusionOptions& options) {
  const LocalFrame frame(flight.Origin());
  const int64_t t0 = flight.imu.samples.front().t_ns, t1 = flight.imu.samples.back().t_ns;
  const int64_t span = t1 - t0;
  const int64_t t_a = t0 + span * 4 / 10, t_b = t0 + span * 6 / 10, t_c = t0 + span * 8 / 10;
  (void)s;

  std::vector<ForwardState> kept;
  FusionReport r1;
  const FusedTrajectory first = FuseFlightFrom(Crop(flight, t_b), frame, options, nullptr, {t_a}, &kept, &r1);
  ASSERT_EQ(kept.size(), 1u);
  EXPECT_GE(kept[0].t_ns, t_a);
  EXPECT_LT(kept[0].t_ns, t_a + static_cast<int64_t>(options.max_node_interval_s * 1e9) + 10'000'000);
  // The same as FuseFlight on that crop.
  ExpectSameOnWindow(FuseFlight(Crop(flight, t_b), frame, options, nullptr), first, first.start_t_ns());

  // Continued over [kept, t_c], with the samples before it and without.
  FusionReport full_report;
  const FusedTrajectory full = FuseFlight(Crop(flight, t_c), frame, options, &full_report);
  std::vector<ForwardState> kept2;
  FusionReport r2;
  const FusedTrajectory cont =
      FuseFlightFrom(Crop(flight, t_c, kept[0].t_ns), frame, options, &kept[0], {t_b}, &kept2, &r2);
  ExpectSameOnWindow(full, cont, kept[0].t_ns);
  ExpectSameOnWindow(full, FuseFlightFrom(Crop(flight, t_c), frame, options, &kept[0], {}, nullptr, nullptr),
                     kept[0].t_ns);
  // The counters continue the kept state's.
  EXPECT_EQ(r2.gnss_used, full_report.gnss_used);
  EXPECT_EQ(r2.gnss_rejected, full_report.gnss_rejected);
  EXPECT_EQ(r2.gnss_rejected_t_ns, full_report.gnss_rejected_t_ns);
  EXPECT_EQ(r2.heading_used, full_report.heading_used);
  EXPECT_EQ(r2.gating_resets, full_report.gating_resets);
  EXPECT_EQ(r2.gnss_outside, full_report.gnss_outside);
  EXPECT_LT(r2.imu_samples, full_report.imu_samples * 6 / 10);

  // A state kept by the continuation, continued to the end.
  ASSERT_EQ(kept2.size(), 1u);
  const FusedTrajectory full_end = FuseFlight(flight, frame, options, nullptr);
  ExpectSameOnWindow(full_end, FuseFlightFrom(flight, frame, options, &kept2[0], {}, nullptr, nullptr),
                     kept2[0].t_ns);
}

TEST(FuseFlightFrom, ContinuesBitForBitRtk) {
  const sim::SimulatedFlight& s = Sim(sim::GnssMode::kRtk);
  CheckRestart(s, s.flight, FusionOptions());
  FusionOptions online;
  online.online = true;
  CheckRestart(s, s.flight, online);
}

TEST(FuseFlightFrom, ContinuesBitForBitSinglePoint) {
  const sim::SimulatedFlight& s = Sim(sim::GnssMode::kSingle);
  CheckRestart(s, s.flight, FusionOptions());
}

// A run of rejected fixes across the kept state: the gating streak (and the
// time it started) must carry over, or the gating reset of the full run
// happens at another fix (or not at all) in the continuation.
TEST(FuseFlightFrom, GatingStreakCarriesOver) {
  const sim::SimulatedFlight& s = Sim(sim::GnssMode::kRtk);
  Flight flight = s.flight;
  const LocalFrame frame(flight.Origin());
  FusionOptions options;
  options.gating.max_consecutive_rejections = 6;
  // Fixes [k, k + 6) moved by 20 m: five rejections, then a reset at the sixth.
  auto& g = flight.gnss.samples;
  size_t k = g.size() * 3 / 10;
  while (g[k].fix != GnssFix::kRtkFixed) ++k;
  for (size_t i = k; i < k + 6; ++i)
    g[i].position = frame.ToGeodetic(frame.ToEnu(g[i].position) + Eigen::Vector3d(20, 0, 0));
  const int64_t t_keep = g[k + 2].t_ns;  // the node of the third bad fix (streak 3)
  const int64_t t_end = g[k].t_ns + 20'000'000'000LL;
  FusionReport full_report;
  const FusedTrajectory full = FuseFlight(Crop(flight, t_end), frame, options, &full_report);
  ASSERT_GE(full_report.gating_resets, 1);
  ASSERT_GE(full_report.gnss_rejected, 5);
  std::vector<ForwardState> kept;
  FuseFlightFrom(Crop(flight, t_keep + 5'000'000'000LL), frame, options, nullptr, {t_keep}, &kept, nullptr);
  ASSERT_EQ(kept.size(), 1u);
  EXPECT_EQ(kept[0].position_streak, 3);
  FusionReport r;
  const FusedTrajectory cont =
      FuseFlightFrom(Crop(flight, t_end, kept[0].t_ns), frame, options, &kept[0], {}, nullptr, &r);
  ExpectSameOnWindow(full, cont, kept[0].t_ns);
  EXPECT_EQ(r.gating_resets, full_report.gating_resets);
  EXPECT_EQ(r.gnss_rejected, full_report.gnss_rejected);
  EXPECT_EQ(r.gnss_rejected_t_ns, full_report.gnss_rejected_t_ns);
  // Without the streak the continuation would differ.
  ForwardState forgot = kept[0];
  forgot.position_streak = 0;
  const FusedTrajectory wrong =
      FuseFlightFrom(Crop(flight, t_end, kept[0].t_ns), frame, options, &forgot, {}, nullptr, nullptr);
  EXPECT_FALSE(Same(wrong.samples().back(), full.samples().back()));
}

TEST(FuseFlightFrom, RejectsAFlightWithoutTheKeptSample) {
  const sim::SimulatedFlight& s = Sim(sim::GnssMode::kRtk);
  const LocalFrame frame(s.flight.Origin());
  const int64_t t0 = s.flight.imu.samples.front().t_ns;
  std::vector<ForwardState> kept;
  FuseFlightFrom(Crop(s.flight, t0 + 20'000'000'000LL), frame, FusionOptions(), nullptr,
                 {t0 + 10'000'000'000LL}, &kept, nullptr);
  ASSERT_EQ(kept.size(), 1u);
  Flight other = Crop(s.flight, t0 + 30'000'000'000LL, kept[0].t_ns);
  other.imu.samples.front().gyro_radps.x() += 1e-9;
  EXPECT_THAT([&] { FuseFlightFrom(other, frame, FusionOptions(), &kept[0], {}, nullptr, nullptr); },
              ::testing::ThrowsMessage<InputError>(::testing::HasSubstr("kept state's sample")));
  EXPECT_THROW(FuseFlightFrom(s.flight, frame, FusionOptions(), nullptr, {5, 3}, &kept, nullptr),
               OptionsError);
}

// A flight fused as it grows, every 8 s, with a 20 s window: each Fuse
// equals FuseFlight over the samples so far on its window, bit for bit, and
// reads only the samples from ImuNeededFrom() on; the priors of the frames
// before the window (from the kept record) stay within 1 cm of the full
// fusion's at each step (rotation: see below).
TEST(WindowedFusion, EqualsFullFusionOnTheWindowAndCloseBefore) {
  const sim::SimulatedFlight& s = Sim(sim::GnssMode::kRtk);
  const Flight& flight = s.flight;
  const LocalFrame frame(flight.Origin());
  const FusionOptions options;
  WindowedFusion wf(20.0);
  const int64_t t0 = flight.imu.samples.front().t_ns, t1 = flight.imu.samples.back().t_ns;
  int windowed = 0;
  double worst_m = 0, worst_deg = 0, late_deg = 0;
  std::vector<std::optional<PoseWithCovariance>> priors;
  for (int64_t end = t0 + 12'000'000'000LL;; end += 8'000'000'000LL) {
    end = std::min(end, t1);
    SCOPED_TRACE("end " + std::to_string(end));
    const Flight crop = Crop(flight, end);
    const int64_t needed = wf.ImuNeededFrom();
    priors = wf.Fuse(Crop(flight, end, needed), frame, options, nullptr);
    const FusedTrajectory full = FuseFlight(crop, frame, options, nullptr);
    ExpectSameOnWindow(full, wf.trajectory(), wf.trajectory().start_t_ns());
    if (wf.trajectory().start_t_ns() > full.start_t_ns()) {
      ++windowed;
      EXPECT_LE(wf.trajectory().start_t_ns(), end - 20'000'000'000LL);
      EXPECT_GE(wf.trajectory().start_t_ns(), end - 36'000'000'000LL);  // window + step + 8 s
      // A settled restart point (forward tilt sigma < 0.25 deg).
      EXPECT_LT(wf.trajectory().nodes().front().covariance_after(0, 0), std::pow(0.25 * M_PI / 180, 2));
    }
    const std::vector<PoseWithCovariance> cams = CameraPriors(crop, full);
    ASSERT_EQ(priors.size(), cams.size());
    for (size_t i = 0; i < cams.size(); ++i) {
      ASSERT_TRUE(priors[i].has_value()) << i;
      const Rigid3d& a = priors[i]->world_from_x;
      const Rigid3d& b = cams[i].world_from_x;
      if (wf.trajectory().Covers(crop.cam.frames[i].t_ns)) {
        EXPECT_EQ(a.translation, b.translation);
        EXPECT_EQ(a.rotation.coeffs(), b.rotation.coeffs());
        EXPECT_EQ(priors[i]->covariance, cams[i].covariance);
      } else {
        worst_m = std::max(worst_m, (a.translation - b.translation).norm());
        worst_deg = std::max(worst_deg, a.rotation.angularDistance(b.rotation) * 180 / M_PI);
        if (crop.cam.frames[i].t_ns - t0 > 34'000'000'000LL)
          late_deg = std::max(late_deg, a.rotation.angularDistance(b.rotation) * 180 / M_PI);
      }
    }
    // Body poses before the window: the record, close to the full smoother's.
    for (int64_t t = full.start_t_ns() + 1'000'000; t < wf.trajectory().start_t_ns(); t += 1'234'567'891) {
      const std::optional<Rigid3d> p = wf.BodyPose(t);
      ASSERT_TRUE(p.has_value());
      EXPECT_LT((p->translation - full.WorldFromBody(t).translation).norm(), 0.01);
    }
    EXPECT_FALSE(wf.BodyPose(end + 1).has_value());
    if (end == t1) break;
  }
  EXPECT_GE(windowed, 3);
  EXPECT_GT(worst_m, 0.0);  // (the record is not the full smoother's)
  EXPECT_LT(worst_m, 0.01);
  // The first strip's attitude settles only after the first turn: frozen by
  // a 20 s window before it, its frames' record was off by up to 0.28 deg;
  // with restarts only from settled states (windowed_fusion.h) < 0.005 deg.
  EXPECT_LT(worst_deg, 0.01);
  EXPECT_LT(late_deg, 0.005);
  std::printf(
      "priors before the window vs the full fusion: at most %.2f mm, %.4f deg (after 34 s: %.4f deg)\n",
      1e3 * worst_m, worst_deg, late_deg);
}

}  // namespace
}  // namespace fusion
}  // namespace orthofuse
