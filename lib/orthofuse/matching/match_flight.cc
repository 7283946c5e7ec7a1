#include "orthofuse/matching/match_flight.h"

#include <cstdio>
#include <ctime>
#include <exception>
#include <stdexcept>

#include "orthofuse/util/error.h"
#include "orthofuse/util/timer.h"

namespace orthofuse {
namespace matching {
namespace {

double ProcessCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

void RethrowFirst(const std::vector<std::exception_ptr>& errors) {
  for (const std::exception_ptr& e : errors) {
    if (e) std::rethrow_exception(e);
  }
}

}  // namespace

std::string MatchFlightOptions::Validate() const {
  std::string p = matcher.Validate();
  if (!p.empty()) return "matcher." + p;
  p = verify.Validate();
  if (!p.empty()) return "verify." + p;
  return "";
}

std::string MatchFlightStats::Summary() const {
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "%zu pairs, %zu verified; candidates %zu, comparisons %.4g, putative %zu, inliers %zu (ratio %.3f); "
                "wall s: prepare %.3f, match %.3f, verify %.3f, total %.3f; CPU s: prepare %.3f, match %.3f, "
                "verify %.3f",
                num_pairs, num_verified, num_candidates, static_cast<double>(num_comparisons), num_putative, num_inliers, InlierRatio(), prepare_seconds,
                match_seconds, verify_seconds, total_seconds, prepare_cpu_seconds, match_cpu_seconds,
                verify_cpu_seconds);
  return buf;
}

std::vector<PairMatches> MatchFlight(const std::vector<feature::FeatureSet>& features,
                                     const std::vector<CameraPrior>& priors, const CameraModel& camera,
                                     const Ground& ground, const std::vector<ImagePair>& pairs,
                                     const MatchFlightOptions& options, MatchFlightStats* stats) {
  const std::string problem = options.Validate();
  if (!problem.empty()) throw OptionsError("MatchFlightOptions: " + problem);
  if (features.size() != priors.size()) {
    throw std::invalid_argument("MatchFlight: " + std::to_string(features.size()) + " feature sets but " +
                                std::to_string(priors.size()) + " priors");
  }
  std::vector<uint8_t> used(features.size(), 0);
  for (const ImagePair& p : pairs) {
    if (p.a >= features.size() || p.b >= features.size() || p.a == p.b) {
      throw std::invalid_argument("MatchFlight: pair (" + std::to_string(p.a) + ", " + std::to_string(p.b) +
                                  ") is not two distinct frames of " + std::to_string(features.size()));
    }
    used[p.a] = used[p.b] = 1;
  }
  MatcherOptions mopt = options.matcher;
  mopt.seed = options.seed;
  const std::unique_ptr<Matcher> matcher = CreateMatcher(mopt, camera);
  Timer total;

  // 1. Per-frame preparation (only frames that take part in a pair).
  Timer t;
  double cpu = ProcessCpuSeconds();
  std::vector<PreparedFrame> prepared(features.size());
  std::vector<std::exception_ptr> errors(std::max(features.size(), pairs.size()));
  const long nf = static_cast<long>(features.size());
#pragma omp parallel for schedule(dynamic, 1)
  for (long i = 0; i < nf; ++i) {
    if (!used[i]) continue;
    try {
      prepared[i] = PrepareFrame(static_cast<uint32_t>(i), features[i], priors[i], camera, ground, mopt);
    } catch (...) {
      errors[i] = std::current_exception();
    }
  }
  RethrowFirst(errors);
  const double prepare_s = t.ElapsedSeconds();
  const double prepare_cpu = ProcessCpuSeconds() - cpu;
  cpu = ProcessCpuSeconds();

  // 2. Putative matches. Pairs are handed out dynamically (their cost varies
  // with overlap); each result goes to its own slot.
  t.Restart();
  const long np = static_cast<long>(pairs.size());
  std::vector<PutativeMatches> putative(pairs.size());
#pragma omp parallel for schedule(dynamic, 1)
  for (long k = 0; k < np; ++k) {
    try {
      putative[k] = matcher->Match(prepared[pairs[k].a], prepared[pairs[k].b]);
    } catch (...) {
      errors[k] = std::current_exception();
    }
  }
  RethrowFirst(errors);
  const double match_s = t.ElapsedSeconds();
  const double match_cpu = ProcessCpuSeconds() - cpu;
  cpu = ProcessCpuSeconds();

  // 3. Verification.
  t.Restart();
  std::vector<PairMatches> out(pairs.size());
  uint64_t comparisons = 0;
  for (const PutativeMatches& pm : putative) comparisons += pm.num_comparisons;
#pragma omp parallel for schedule(dynamic, 1)
  for (long k = 0; k < np; ++k) {
    try {
      const ImagePair& p = pairs[k];
      const PutativeMatches& pm = putative[k];
      PairMatches& r = out[k];
      r.frame_a = p.a;
      r.frame_b = p.b;
      r.num_candidates = pm.num_candidates;
      r.num_putative = static_cast<uint32_t>(pm.matches.size());
      r.match_seconds = pm.seconds;
      Timer vt;
      const Verification v = VerifyPair(prepared[p.a].normalized, prepared[p.b].normalized, pm.matches, camera,
                                        options.verify, PairSeed(options.seed, p.a, p.b));
      r.verify_seconds = vt.ElapsedSeconds();
      r.verified = v.verified;
      if (v.verified) {
        r.matches.reserve(v.num_inliers);
        for (size_t i = 0; i < pm.matches.size(); ++i) {
          if (v.inlier[i]) r.matches.push_back(pm.matches[i]);
        }
        r.b_from_a_rotation = v.b_from_a_rotation;
        r.b_from_a_direction = v.b_from_a_direction;
      }
    } catch (...) {
      errors[k] = std::current_exception();
    }
  }
  RethrowFirst(errors);
  const double verify_s = t.ElapsedSeconds();
  const double verify_cpu = ProcessCpuSeconds() - cpu;

  if (stats) {
    *stats = MatchFlightStats();
    stats->num_pairs = pairs.size();
    for (const PairMatches& r : out) {
      stats->num_verified += r.verified;
      stats->num_candidates += r.num_candidates;
      stats->num_putative += r.num_putative;
      stats->num_inliers += r.matches.size();
    }
    stats->num_comparisons = comparisons;
    stats->prepare_seconds = prepare_s;
    stats->match_seconds = match_s;
    stats->verify_seconds = verify_s;
    stats->prepare_cpu_seconds = prepare_cpu;
    stats->match_cpu_seconds = match_cpu;
    stats->verify_cpu_seconds = verify_cpu;
    stats->total_seconds = total.ElapsedSeconds();
  }
  return out;
}

}  // namespace matching
}  // namespace orthofuse
