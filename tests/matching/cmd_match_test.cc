// `orthofuse match FLIGHT OUT` run as a program on a small simulated flight:
// exit codes, the files written and their content against the simulator's
// truth, and the rejection of bad flags.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "orthofuse/sim/simulator.h"
#include "testing/pose_matchers.h"
#include "testing/synthetic_flight.h"
#include "testing/run_cli.h"

namespace orthofuse {
namespace {

using ::testing::HasSubstr;

using Result = testing::CliResult;

// The orthofuse binary under test with `args`.
Result RunCli(const std::string& args) { return testing::RunCli(ORTHOFUSE_BIN, args); }

std::vector<std::vector<std::string>> ReadCsv(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cells.push_back(c);
    rows.push_back(cells);
  }
  return rows;
}

class MatchCommandTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    testing::SmallFlightSpec spec;
    spec.seed = 5;
    spec.frames = 16;
    spec.strips = 2;
    spec.width = 640;
    spec.height = 360;
    sim_ = new sim::SimulatedFlight(testing::SmallFlight(spec));
    dir_ = new std::string(testing::WriteSmallFlight(*sim_, "cmd_match"));
  }
  static void TearDownTestSuite() {
    delete sim_;
    delete dir_;
  }
  static sim::SimulatedFlight* sim_;
  static std::string* dir_;
};
sim::SimulatedFlight* MatchCommandTest::sim_ = nullptr;
std::string* MatchCommandTest::dir_ = nullptr;

TEST_F(MatchCommandTest, WritesVerifiedPairsWhoseMatchesAreTrueCorrespondences) {
  const std::string out = *dir_ + "/out_bf";
  const Result r = RunCli("match " + *dir_ + "/flight " + out + " --matcher bf --homogenize 4");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("matcher bf"));
  ASSERT_TRUE(std::filesystem::exists(out + "/summary.txt"));

  const auto pairs = ReadCsv(out + "/pairs.csv");
  const auto matches = ReadCsv(out + "/matches.csv");
  ASSERT_GE(pairs.size(), 16u);  // at least the sequential neighbours + pairs across the two strips
  size_t verified = 0, cross_verified = 0, inliers = 0, overlapping = 0, overlapping_verified = 0;
  std::set<std::pair<int, int>> pair_set;
  for (const auto& p : pairs) {
    ASSERT_EQ(p.size(), 24u);
    const int a = std::stoi(p[0]), b = std::stoi(p[1]);
    EXPECT_LT(a, b);
    pair_set.insert({a, b});
    const bool overlaps = std::stod(p[5]) >= 0.3;  // footprint overlap (pairs at a turn may share little)
    overlapping += overlaps;
    if (p[9] == "1") {
      overlapping_verified += overlaps;
      ++verified;
      cross_verified += sim_->truth.frame_strip[a] != sim_->truth.frame_strip[b];
    }
    inliers += std::stoul(p[8]);
  }
  EXPECT_GE(verified, pairs.size() * 3 / 4);
  EXPECT_GE(overlapping, pairs.size() / 2);
  EXPECT_GE(overlapping_verified, overlapping * 19 / 20) << "of " << overlapping;
  EXPECT_GE(cross_verified, 4u);
  // matches.csv holds exactly the inliers counted in pairs.csv, of listed pairs.
  ASSERT_EQ(matches.size(), inliers);
  ASSERT_GT(inliers, 2000u);

  // Each match, lifted from A with A's TRUE pose onto the true ground and
  // projected with B's TRUE pose, lands within 2 px of B's keypoint.
  const CameraModel& cam = sim_->flight.cam.model;
  size_t correct = 0;
  for (const auto& m : matches) {
    ASSERT_EQ(m.size(), 9u);
    const int a = std::stoi(m[0]), b = std::stoi(m[1]);
    ASSERT_TRUE(pair_set.count({a, b}));
    const Eigen::Vector2d ka(std::stod(m[5]), std::stod(m[6])), kb(std::stod(m[7]), std::stod(m[8]));
    const Rigid3d& wa = sim_->truth.world_from_cam[a];
    const Eigen::Vector3d ray = wa.rotation * cam.Unproject(ka);
    double t = 0;
    if (!sim_->scene->IntersectGround(wa.translation, ray, 1e4, &t)) continue;
    Eigen::Vector2d q;
    if (!cam.Project(sim_->truth.world_from_cam[b].Inverse() * (wa.translation + t * ray), &q)) continue;
    correct += (q - kb).norm() <= 2.0;
  }
  EXPECT_GE(static_cast<double>(correct) / matches.size(), 0.95) << correct << " of " << matches.size();
}

TEST_F(MatchCommandTest, UnguidedBaselineRunsOnTheSamePairs) {
  const Result guided = RunCli("match " + *dir_ + "/flight " + *dir_ + "/out_g --matcher flann --quiet");
  const Result unguided = RunCli("match " + *dir_ + "/flight " + *dir_ + "/out_u --matcher bf-noprior --quiet");
  ASSERT_EQ(guided.exit_code, 0) << guided.output;
  ASSERT_EQ(unguided.exit_code, 0) << unguided.output;
  EXPECT_EQ(guided.output, "");  // --quiet prints errors only
  const auto g = ReadCsv(*dir_ + "/out_g/pairs.csv");
  const auto u = ReadCsv(*dir_ + "/out_u/pairs.csv");
  ASSERT_EQ(g.size(), u.size());
  for (size_t i = 0; i < g.size(); ++i) {
    EXPECT_EQ(g[i][0], u[i][0]);
    EXPECT_EQ(g[i][1], u[i][1]);
  }
  std::ifstream s(*dir_ + "/out_u/summary.txt");
  std::stringstream ss;
  ss << s.rdbuf();
  EXPECT_THAT(ss.str(), HasSubstr("matcher bf-noprior"));
}

TEST_F(MatchCommandTest, BadFlagsAndInputsGiveUsageAndInputErrors) {
  const std::string flight = *dir_ + "/flight";
  Result r = RunCli("match " + flight + " " + *dir_ + "/bad --matcher sift");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("--matcher"));
  r = RunCli("match " + flight + " " + *dir_ + "/bad --homogenize -1");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("--homogenize"));
  r = RunCli("match " + flight + " " + *dir_ + "/bad --features surf");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  r = RunCli("match " + flight);  // OUT missing
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_FALSE(std::filesystem::exists(*dir_ + "/bad"));
  r = RunCli("match /nonexistent/flight " + *dir_ + "/bad");
  EXPECT_EQ(r.exit_code, 3) << r.output;
  EXPECT_THAT(r.output, HasSubstr("/nonexistent/flight"));
  r = RunCli("match --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("--homogenize"));
}

}  // namespace
}  // namespace orthofuse
