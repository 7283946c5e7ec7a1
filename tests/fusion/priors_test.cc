#include "orthofuse/fusion/priors.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "orthofuse/fusion/ekf.h"
#include "orthofuse/util/error.h"
#include "testing/pose_matchers.h"

namespace orthofuse {
namespace fusion {
namespace {

using ::testing::HasSubstr;

// A straight, level trajectory at 10 m/s along east, turning at 0.2 rad/s
// about up, with a known covariance at every node.
FusedTrajectory MakeTrajectory(const Eigen::Matrix<double, 6, 6>& cov) {
  std::vector<FusedTrajectory::Sample> samples;
  for (int i = 0; i <= 200; ++i) {
    FusedTrajectory::Sample s;
    s.t_ns = 5000000000LL + i * 5000000LL;
    const double t = 0.005 * i;
    s.world_from_body = Eigen::Quaterniond(Eigen::AngleAxisd(0.2 * t, Eigen::Vector3d::UnitZ()));
    s.p_in_world = Eigen::Vector3d(10 * t, 0, 50);
    s.v_in_world = Eigen::Vector3d(10, 0, 0);
    samples.push_back(s);
  }
  std::vector<FusedTrajectory::Node> nodes(2);
  nodes[0].t_ns = samples.front().t_ns;
  nodes[1].t_ns = samples.back().t_ns;
  for (auto& n : nodes) n.covariance_before = n.covariance_after = cov;
  return FusedTrajectory(std::move(samples), std::move(nodes), true);
}

Eigen::Matrix<double, 6, 6> SomeCovariance() {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Matrix<double, 6, 6> a;
  for (int i = 0; i < 36; ++i) a.data()[i] = u(rng);
  Eigen::Matrix<double, 6, 6> c = a * a.transpose();
  c.topLeftCorner<3, 3>() *= 1e-4;  // ~0.6 deg
  c.topRightCorner<3, 3>() *= 1e-2;
  c.bottomLeftCorner<3, 3>() *= 1e-2;
  c.bottomRightCorner<3, 3>() *= 1e-2;  // ~10 cm
  return 0.5 * (c + c.transpose());
}

TEST(SensorPoseTest, ComposesTheExtrinsicAndPropagatesTheCovariance) {
  const Eigen::Matrix<double, 6, 6> cov = SomeCovariance();
  const FusedTrajectory traj = MakeTrajectory(cov);
  const Rigid3d body_from_sensor(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX())),
                                 Eigen::Vector3d(0.3, -0.2, -0.5));
  const int64_t t = 5000000000LL + 300000000LL + 1234;
  const PoseWithCovariance s = SensorPose(traj, t, body_from_sensor);
  const Rigid3d expected = traj.WorldFromBody(t) * body_from_sensor;
  EXPECT_THAT(s.world_from_x, orthofuse::testing::PoseNear(expected, 1e-12, 1e-9));
  // Velocity of the sensor origin: v + w x (R t_bs), w = 0.2 rad/s about up.
  const Eigen::Vector3d lever = traj.WorldFromBody(t).rotation * body_from_sensor.translation;
  EXPECT_LT(
      (s.velocity_in_world - (Eigen::Vector3d(10, 0, 0) + Eigen::Vector3d(0, 0, 0.2).cross(lever))).norm(),
      1e-9);
  // Covariance by finite differences of the composition: perturb the body
  // pose by each basis error (world rotation, position) and read the sensor
  // pose error in the same parametrisation.
  const Rigid3d body = traj.WorldFromBody(t);
  Eigen::Matrix<double, 6, 6> j;
  const double eps = 1e-7;
  for (int k = 0; k < 6; ++k) {
    Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
    d(k) = eps;
    const Rigid3d perturbed(ExpQuat(d.head<3>()) * body.rotation, body.translation + d.tail<3>());
    const Rigid3d sp = perturbed * body_from_sensor;
    j.col(k).head<3>() = LogQuat(sp.rotation * s.world_from_x.rotation.conjugate()) / eps;
    j.col(k).tail<3>() = (sp.translation - s.world_from_x.translation) / eps;
  }
  EXPECT_LT((s.covariance - j * cov * j.transpose()).cwiseAbs().maxCoeff(), 1e-8);
}

Flight FlightWithFrames(const FusedTrajectory& traj, int n) {
  Flight f;
  f.name = "priors";
  f.cam.body_from_cam = Rigid3d(Eigen::Quaterniond(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX())),
                                Eigen::Vector3d(0.05, 0, -0.1));
  for (int i = 0; i < n; ++i) {
    f.cam.frames.push_back({traj.start_t_ns() + 1 + i * 97000003LL, "img_" + std::to_string(i) + ".jpg"});
  }
  return f;
}

TEST(CameraPriorsTest, WritesTumAndSigmasThatReadBackExactly) {
  const FusedTrajectory traj = MakeTrajectory(SomeCovariance());
  const Flight flight = FlightWithFrames(traj, 10);
  const std::vector<PoseWithCovariance> cams = CameraPriors(flight, traj);
  ASSERT_EQ(cams.size(), 10u);
  const std::string dir = orthofuse::testing::MakeTempDir("priors") + "/out/nested";
  const LocalFrame frame(GeodeticPoint{45.05, 7.6, 260});
  WriteCameraPriors(flight, frame, cams, dir);

  // TUM: '#' header naming the frame, then "t tx ty tz qx qy qz qw".
  std::ifstream in(dir + "/prior_trajectory.txt");
  std::string line;
  int data_lines = 0;
  bool header_names_origin = false;
  while (std::getline(in, line)) {
    if (line[0] == '#') {
      header_names_origin |=
          line.find("ENU at lat 45.050000000 deg, lon 7.600000000 deg") != std::string::npos;
      continue;
    }
    std::istringstream ss(line);
    std::string tok;
    int fields = 0;
    while (ss >> tok) ++fields;
    EXPECT_EQ(fields, 8) << line;
    if (data_lines == 0) {
      EXPECT_EQ(line.rfind("5.000000001 ", 0), 0u) << line;
    }
    ++data_lines;
  }
  EXPECT_TRUE(header_names_origin);
  EXPECT_EQ(data_lines, 10);

  const std::vector<PoseWithCovariance> back = ReadCameraPriors(dir);
  ASSERT_EQ(back.size(), cams.size());
  for (size_t i = 0; i < cams.size(); ++i) {
    EXPECT_EQ(back[i].t_ns, cams[i].t_ns);
    EXPECT_THAT(back[i].world_from_x, orthofuse::testing::PoseNear(cams[i].world_from_x, 1e-6, 1e-6));
    for (int k = 0; k < 6; ++k) {
      const double scale = k < 3 ? 180 / M_PI : 1.0;  // written in deg / m with 6 decimals
      EXPECT_NEAR(std::sqrt(back[i].covariance(k, k)) * scale, std::sqrt(cams[i].covariance(k, k)) * scale,
                  1e-6);
    }
  }
  // Atomic writes leave no temporaries behind.
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  }
}

TEST(CameraPriorsTest, QueriesOutsideTheTrajectoryThrow) {
  const FusedTrajectory traj = MakeTrajectory(SomeCovariance());
  Flight flight = FlightWithFrames(traj, 3);
  flight.cam.frames.back().t_ns = traj.end_t_ns() + 1;
  EXPECT_THROW(CameraPriors(flight, traj), std::out_of_range);
  EXPECT_TRUE(RadarPriors(flight, traj).empty());  // no radar
  flight.cam.frames.pop_back();
  const LocalFrame frame(GeodeticPoint{45.05, 7.6, 260});
  const std::vector<PoseWithCovariance> cams = CameraPriors(flight, traj);
  flight.cam.frames.push_back(flight.cam.frames.back());
  EXPECT_THROW(WriteCameraPriors(flight, frame, cams, orthofuse::testing::MakeTempDir("mismatch")),
               std::invalid_argument);
}

TEST(CameraPriorsTest, ReaderNamesFileAndLineOfBadContent) {
  const std::string dir = orthofuse::testing::MakeTempDir("bad_priors");
  {
    std::ofstream(dir + "/prior_trajectory.txt") << "# header\n1.5 0 0 0 0 0 0 1\n2.5 0 0 0 0 0 0\n";
    std::ofstream(dir + "/prior_sigmas.csv") << "#frame,...\n";
  }
  try {
    ReadCameraPriors(dir);
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), dir + "/prior_trajectory.txt");
    EXPECT_EQ(e.line(), 3);
    EXPECT_THAT(e.problem(), HasSubstr("expected 8 fields"));
  }
  {
    std::ofstream(dir + "/prior_trajectory.txt") << "1.5 0 0 0 0 0 0 1\n";
    std::ofstream(dir + "/prior_sigmas.csv") << "#frame,...\n0,1500000001,a.jpg,1,1,1,1,1,1\n";
  }
  try {
    ReadCameraPriors(dir);
    FAIL() << "no exception";
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 2);
    EXPECT_THAT(e.problem(), HasSubstr("timestamp differs"));
  }
}

TEST(FormatSecondsTest, IsExactToTheNanosecond) {
  EXPECT_EQ(FormatSecondsExact(0), "0.000000000");
  EXPECT_EQ(FormatSecondsExact(1700000000123456789LL), "1700000000.123456789");
  EXPECT_EQ(FormatSecondsExact(-1500000000LL), "-1.500000000");
  EXPECT_EQ(FormatSecondsExact(-5), "-0.000000005");
  EXPECT_EQ(FormatSecondsExact(INT64_MIN), "-9223372036.854775808");
}

}  // namespace
}  // namespace fusion
}  // namespace orthofuse
