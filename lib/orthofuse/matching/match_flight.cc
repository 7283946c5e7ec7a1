#include "orthofuse/matching/match_flight.h"

#include <algorithm>
#include <cstdio>
#include <ctime>
#include <exception>
#include <limits>
#include <memory>
#include <numeric>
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
  if (batch_frames < 0) return "batch_frames must be >= 0 (got " + std::to_string(batch_frames) + ")";
  return "";
}

std::string MatchFlightStats::Summary() const {
  char buf[768];
  std::snprintf(
      buf, sizeof(buf),
      "%zu pairs, %zu verified; candidates %zu, comparisons %.4g, putative %zu, inliers %zu (ratio %.3f); "
      "wall s: prepare %.3f, match %.3f, verify %.3f, total %.3f; CPU s: prepare %.3f, match %.3f, "
      "verify %.3f; %zu batches, peak %zu prepared frames (%.1f MB), %zu putative matches",
      num_pairs, num_verified, num_candidates, static_cast<double>(num_comparisons), num_putative,
      num_inliers, InlierRatio(), prepare_seconds, match_seconds, verify_seconds, total_seconds,
      prepare_cpu_seconds, match_cpu_seconds, verify_cpu_seconds, num_batches, peak_prepared_frames,
      peak_prepared_bytes / 1e6, peak_putative_matches);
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
  const size_t nf = features.size();
  // Step of a pair = its later frame; per frame the first and last step of
  // its pairs (kNone: in no pair, never prepared).
  constexpr uint32_t kNone = std::numeric_limits<uint32_t>::max();
  std::vector<uint32_t> first_step(nf, kNone), last_step(nf, 0);
  // Pairs of step j: step_pairs[step_start[j] .. step_start[j + 1]).
  std::vector<uint32_t> step_start(nf + 1, 0);
  for (const ImagePair& p : pairs) {
    if (p.a >= nf || p.b >= nf || p.a == p.b) {
      throw std::invalid_argument("MatchFlight: pair (" + std::to_string(p.a) + ", " + std::to_string(p.b) +
                                  ") is not two distinct frames of " + std::to_string(nf));
    }
    const uint32_t step = std::max(p.a, p.b);
    ++step_start[step + 1];
    for (const uint32_t f : {p.a, p.b}) {
      first_step[f] = std::min(first_step[f], step);
      last_step[f] = std::max(last_step[f], step);
    }
  }
  std::partial_sum(step_start.begin(), step_start.end(), step_start.begin());
  std::vector<uint32_t> step_pairs(pairs.size());
  {
    std::vector<uint32_t> fill(step_start.begin(), step_start.end() - 1);
    for (size_t k = 0; k < pairs.size(); ++k) {
      step_pairs[fill[std::max(pairs[k].a, pairs[k].b)]++] = static_cast<uint32_t>(k);
    }
  }
  // Frames by first step (ascending), so a batch prepares a contiguous run.
  std::vector<uint32_t> by_first;
  for (uint32_t i = 0; i < nf; ++i) {
    if (first_step[i] != kNone) by_first.push_back(i);
  }
  std::stable_sort(by_first.begin(), by_first.end(),
                   [&](uint32_t x, uint32_t y) { return first_step[x] < first_step[y]; });

  MatcherOptions mopt = options.matcher;
  mopt.seed = options.seed;
  const std::unique_ptr<Matcher> matcher = CreateMatcher(mopt, camera);
  Timer total;
  std::vector<PairMatches> out(pairs.size());
  // prepared[i] is null outside frame i's life; alive lists the live frames.
  std::vector<std::unique_ptr<PreparedFrame>> prepared(nf);
  std::vector<size_t> prepared_bytes(nf, 0);
  std::vector<uint32_t> alive;
  size_t alive_bytes = 0;
  MatchFlightStats st;
  st.num_pairs = pairs.size();
  uint64_t comparisons = 0;
  std::vector<std::exception_ptr> errors;
  std::vector<uint32_t> batch_frames, batch_pairs;
  std::vector<PutativeMatches> putative;
  const size_t steps_per_batch = options.batch_frames > 0 ? static_cast<size_t>(options.batch_frames) : nf;
  size_t next_first = 0;  // into by_first
  for (size_t j0 = 0; j0 < nf; j0 += steps_per_batch) {
    const size_t j1 = std::min(nf, j0 + steps_per_batch);
    batch_frames.clear();
    while (next_first < by_first.size() && first_step[by_first[next_first]] < j1) {
      batch_frames.push_back(by_first[next_first++]);
    }
    batch_pairs.assign(step_pairs.begin() + step_start[j0], step_pairs.begin() + step_start[j1]);
    if (batch_frames.empty() && batch_pairs.empty()) continue;
    ++st.num_batches;

    // 1. Preparation of the frames whose first pair is in this batch.
    Timer t;
    double cpu = ProcessCpuSeconds();
    const long nb = static_cast<long>(batch_frames.size());
    errors.assign(std::max(batch_frames.size(), batch_pairs.size()), nullptr);
#pragma omp parallel for schedule(dynamic, 1)
    for (long q = 0; q < nb; ++q) {
      const uint32_t i = batch_frames[q];
      try {
        prepared[i] =
            std::make_unique<PreparedFrame>(PrepareFrame(i, features[i], priors[i], camera, ground, mopt));
        prepared_bytes[i] = PreparedFrameBytes(*prepared[i]);
      } catch (...) {
        errors[q] = std::current_exception();
      }
    }
    RethrowFirst(errors);
    for (const uint32_t i : batch_frames) {
      alive.push_back(i);
      alive_bytes += prepared_bytes[i];
    }
    st.peak_prepared_frames = std::max(st.peak_prepared_frames, alive.size());
    st.peak_prepared_bytes = std::max(st.peak_prepared_bytes, alive_bytes);
    st.prepare_seconds += t.ElapsedSeconds();
    st.prepare_cpu_seconds += ProcessCpuSeconds() - cpu;

    // 2. Putative matches. Pairs are handed out dynamically (their cost varies
    // with overlap); each result goes to its own slot.
    t.Restart();
    cpu = ProcessCpuSeconds();
    const long np = static_cast<long>(batch_pairs.size());
    putative.assign(batch_pairs.size(), PutativeMatches());
#pragma omp parallel for schedule(dynamic, 1)
    for (long q = 0; q < np; ++q) {
      const ImagePair& p = pairs[batch_pairs[q]];
      try {
        putative[q] = matcher->Match(*prepared[p.a], *prepared[p.b]);
      } catch (...) {
        errors[q] = std::current_exception();
      }
    }
    RethrowFirst(errors);
    size_t held = 0;
    for (const PutativeMatches& pm : putative) {
      comparisons += pm.num_comparisons;
      held += pm.matches.size();
    }
    st.peak_putative_matches = std::max(st.peak_putative_matches, held);
    st.match_seconds += t.ElapsedSeconds();
    st.match_cpu_seconds += ProcessCpuSeconds() - cpu;

    // 3. Verification.
    t.Restart();
    cpu = ProcessCpuSeconds();
#pragma omp parallel for schedule(dynamic, 1)
    for (long q = 0; q < np; ++q) {
      try {
        const ImagePair& p = pairs[batch_pairs[q]];
        PutativeMatches& pm = putative[q];
        PairMatches& r = out[batch_pairs[q]];
        r.frame_a = p.a;
        r.frame_b = p.b;
        r.num_candidates = pm.num_candidates;
        r.num_putative = static_cast<uint32_t>(pm.matches.size());
        r.match_seconds = pm.seconds;
        if (!options.verify_pairs) {
          r.matches = std::move(pm.matches);
          continue;
        }
        Timer vt;
        const Rigid3d b_from_a = priors[p.b].world_from_cam.Inverse() * priors[p.a].world_from_cam;
        const Verification v =
            VerifyPair(prepared[p.a]->normalized, prepared[p.b]->normalized, pm.matches, camera,
                       options.verify, PairSeed(options.seed, p.a, p.b), &b_from_a);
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
        errors[q] = std::current_exception();
      }
    }
    RethrowFirst(errors);
    st.verify_seconds += t.ElapsedSeconds();
    st.verify_cpu_seconds += ProcessCpuSeconds() - cpu;

    // Free the frames whose last pair was in this batch.
    size_t kept = 0;
    for (const uint32_t i : alive) {
      if (last_step[i] < j1) {
        prepared[i].reset();
        alive_bytes -= prepared_bytes[i];
      } else {
        alive[kept++] = i;
      }
    }
    alive.resize(kept);
  }
  putative = std::vector<PutativeMatches>();

  if (stats) {
    for (const PairMatches& r : out) {
      st.num_verified += r.verified;
      st.num_candidates += r.num_candidates;
      st.num_putative += r.num_putative;
      if (r.verified) st.num_inliers += r.matches.size();
    }
    st.num_comparisons = comparisons;
    st.total_seconds = total.ElapsedSeconds();
    *stats = st;
  }
  return out;
}

}  // namespace matching
}  // namespace orthofuse
