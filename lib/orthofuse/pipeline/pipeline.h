// The whole pipeline: a survey (a flight folder with IMU/GNSS/radar, or a
// folder of geotagged photos) to an output folder with the orthophoto.
//
//   flight folder:  read -> fuse (EKF) -> radar DTM  --.
//                                                     > Survey -> extract -> pairs -> match -> SfM
//   photo folder:   EXIF/XMP priors -> ground plane  --'      -> DTM (+ SfM points) -> ortho -> report
//
// A Survey is everything the stages after the sensor front end need: the
// camera (model, frames on disk, mask), GNSS, the fused camera priors with
// their covariances, and a terrain to match on. LoadFlightSurvey builds it
// from a flight folder; photo::LoadPhotoSurvey (photo/photo_survey.h) from a
// photo folder; RunSurvey does the rest. Run detects the kind of input.
//
// Output folder (every file written atomically: temp + rename; a re-run
// replaces them; a failed run leaves the previous good files in place):
//   ortho.tif             RGBA GeoTIFF, UTM of the origin (or --epsg)
//   dtm.tif               float32 GeoTIFF, the terrain under the ortho
//   trajectory.txt        TUM, world_from_cam after SfM (ENU at the origin)
//   prior_trajectory.txt  TUM, the priors (+ prior_sigmas.csv)
//   sparse/               COLMAP text model (cameras, images, points3D)
//   points.ply            SfM points, binary PLY, world ENU of the origin (m) + RGB
//   report.json           stage timings, counts, accuracy summaries, warnings
//
//   pipeline::PipelineOptions options;          // Validate() == ""
//   options.progress = [](const pipeline::Progress& p) { ... };
//   pipeline::PipelineReport report = pipeline::Run("flight/", "out/", options);
#pragma once

#include <cstdint>
#include <cstdio>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "orthofuse/feature/extractor.h"
#include "orthofuse/fusion/fusion.h"
#include "orthofuse/geometry/geodesy.h"
#include "orthofuse/geometry/rigid3.h"
#include "orthofuse/matching/match_flight.h"
#include "orthofuse/matching/pair_selection.h"
#include "orthofuse/ortho/frame_prefetch.h"
#include "orthofuse/ortho/ortho_terrain.h"
#include "orthofuse/ortho/orthophoto.h"
#include "orthofuse/sensor/flight.h"
#include "orthofuse/sfm/incremental_mapper.h"
#include "orthofuse/sfm/reconstruction.h"
#include "orthofuse/sfm/sensor_priors.h"
#include "orthofuse/terrain/radar_terrain.h"
#include "orthofuse/terrain/terrain.h"

namespace orthofuse {
namespace pipeline {

// Where the terrain used for matching came from.
enum class TerrainSource { kRadar, kPlane, kNone };
const char* TerrainSourceName(TerrainSource source);  // "radar", "plane", "none"

// Pairs matched by earlier passes, by (frame_a, frame_b), with the priors
// they were matched with. A pass (and Finish) matches only the selected pairs
// that are not in it (those involving the new frames, and the few that the
// refined priors newly select) or whose priors have since moved by more
// than the reuse tolerance (PriorShiftPx), so the matching cost of a pass is
// bounded by the new frames.
// The matches of a pair may leave memory (SpillBefore: the streaming API's
// pair spill file, StreamConfig::resident_pair_frames): its entry then keeps
// only what the reuse decision needs (the priors, the match count) and where
// the matches went; the cache's reader brings them back, the same bytes, when
// a stage needs them (Matches).
struct CachedPairMatches {
  Rigid3d prior_a, prior_b;  // world_from_cam of frame_a / frame_b when matched
  uint32_t num_matches = 0;  // verified inliers (matches->matches.size(), also once spilled)
  std::unique_ptr<matching::PairMatches> matches;  // null once spilled
  uint64_t spill_offset = 0, spill_bytes = 0;      // once spilled: its record (the reader's)
};

class PairMatchCache {
 public:
  using Key = std::pair<uint32_t, uint32_t>;  // (frame_a, frame_b)
  using Map = std::map<Key, CachedPairMatches>;
  struct Place {  // where spilled matches went
    uint64_t offset = 0, bytes = 0;
  };
  // Stores a pair's matches out of memory (throws on an I/O error).
  using Writer = std::function<Place(const matching::PairMatches&)>;
  // Reads back what a Writer stored for `key` (throws on an I/O error or a
  // damaged record, naming the file).
  using Reader = std::function<matching::PairMatches(const Key& key, const Place& place)>;

  // Adds pair (m.frame_a, m.frame_b) matched with these priors, resident,
  // replacing the cache's entry of that pair (a spilled record of it is then
  // unused).
  void Put(matching::PairMatches m, const Rigid3d& prior_a, const Rigid3d& prior_b);
  // Put of every entry of `other` (all resident); `other` is left empty.
  void Merge(PairMatchCache&& other);
  const CachedPairMatches* Find(uint32_t a, uint32_t b) const;  // null when absent
  // A copy of pair (a, b)'s matches: the resident ones, or read back through
  // the reader. Throws std::out_of_range when the pair is absent, and what
  // the reader throws.
  matching::PairMatches Matches(uint32_t a, uint32_t b) const;
  // Moves the matches of the resident pairs whose frame_b < `frame` out of
  // memory through `write` (in key order) and returns how many. Throws what
  // `write` throws: that pair and the later ones stay resident, the ones
  // written before stay spilled.
  size_t SpillBefore(uint32_t frame, const Writer& write);
  void set_reader(Reader reader) { reader_ = std::move(reader); }

  const Map& pairs() const { return pairs_; }
  size_t size() const { return pairs_.size(); }
  bool empty() const { return pairs_.empty(); }
  void clear();  // also the reader
  size_t num_spilled() const { return num_spilled_; }  // entries whose matches are out of memory
  // Bytes held in memory: keys + entries (each sizeof(Key) +
  // sizeof(CachedPairMatches)) + resident matches (sizeof(PairMatches) +
  // capacity x sizeof(FeatureMatch)); map nodes' own pointers not counted.
  size_t ResidentBytes() const { return resident_bytes_; }
  // What ResidentBytes would be with every pair resident (spilled ones
  // counted at their match count).
  size_t AllResidentBytes() const;

 private:
  Map pairs_;
  Reader reader_;
  std::vector<Key> resident_keys_;  // of the resident entries, in the order they became resident
  size_t resident_bytes_ = 0;
  size_t num_spilled_ = 0;
};

// Input of the stages after the sensor front end.
struct Survey {
  std::string kind;  // "flight" or "photos"
  // Camera (model, body_from_cam, frames: data_dir + filenames, mask) and
  // GNSS (samples at or near the frame times, sigmas, lever arm). IMU and
  // radar may be empty (photo folders).
  Flight flight;
  LocalFrame frame{GeodeticPoint{}};  // world = ENU at this origin
  // One per flight.cam.frames entry: world_from_cam with its 6x6 covariance
  // [rotation (rad), position (m)] (fusion::CameraPriors, or the metadata).
  std::vector<fusion::PoseWithCovariance> camera_priors;
  // Terrain for matching (and for the ortho when there is nothing better).
  terrain::Terrain terrain;
  TerrainSource terrain_source = TerrainSource::kNone;
  // World z of the ground plane used where the terrain has no data, m.
  double ground_height_m = std::numeric_limits<double>::quiet_NaN();
  // true: after SfM, the ortho DTM is built from the SfM points (robust
  // grid) instead of fusing them into `terrain` (no radar).
  bool terrain_from_sfm = false;
  // true: refine the intrinsics in the global BA (no lab calibration).
  bool self_calibrate = false;
  // Width of the images features are extracted from, px; 0 = the
  // extractor's default (large photos are extracted downscaled, the ortho
  // uses full resolution).
  int extraction_width_px = 0;
  std::vector<std::string> warnings;  // non-fatal problems met building it
  // Features already extracted, one per flight.cam.frames entry (the
  // streaming API extracts each frame as it arrives), or empty: the
  // "extract" stage then extracts them. They must be what the extract stage
  // would give with the run's options (ExtractFlightFeatures frame by frame).
  std::vector<feature::FeatureSet> precomputed_features;
  // SfM warm start (the streaming API: the poses of its last provisional
  // pass), one per flight.cam.frames entry or shorter, or empty: frame i with
  // a value is registered at that world_from_cam without PnP or local BA
  // (sfm::IncrementalMapper::RunWarmStarted); the global BA refines all.
  std::vector<std::optional<Rigid3d>> known_world_from_cam;
  // With a warm start: > 0 holds the frames FramesToHoldFixed picks at
  // their known poses through the global BA (the streaming API's bounded
  // passes and Finish, StreamConfig::hold_fixed_recent_frames): its cost
  // then follows the frames still tied to the latest ones, not the flight.
  // 0: the global BA refines all.
  int hold_fixed_recent_frames = 0;
  // Pairs matched before (the streaming API's provisional passes; not
  // owned, may be null): the "match" stage takes a selected pair from it
  // when neither frame's prior moved by more than match_reuse_tolerance_px
  // since (ReusablePair) and matches the others. 0: only pairs matched with
  // exactly these priors are taken (the result is then the batch's, bit for
  // bit).
  const PairMatchCache* matched_pairs = nullptr;
  double match_reuse_tolerance_px = 0;
  // Frames decoded before the run (the streaming API: the latest frames,
  // decoded as they arrived), or null: the ortho stage's frame source
  // (and its prefetch) takes them instead of decoding them again
  // (ortho::WithDecodedFrames). They must be what
  // ortho::FramesFromFlight(flight.cam) decodes, so the output is the same.
  std::shared_ptr<ortho::DecodedFrames> decoded_frames;
};

// Progress of a run: sent at the start (fraction 0) and at the end
// (fraction 1, message = the stage summary) of every stage; the stages
// themselves report no intermediate fractions yet. Called on the thread that
// called Run / RunSurvey.
struct Progress {
  std::string stage;    // "read", "fuse", "terrain", "extract", "match", "sfm", "dtm", "ortho", "report"
  int stage_index = 0;  // 0-based
  int num_stages = 0;
  double fraction = 0;   // of this stage, 0..1
  double elapsed_s = 0;  // since the run started
  std::string message;   // one line, e.g. "84 frames, 2000 features each"
};
using ProgressFn = std::function<void(const Progress&)>;

struct PipelineOptions {
  // Worker threads for every stage (OpenMP; overrides sfm.num_threads and,
  // when > 0, ortho.threads); 0 = all cores (the OpenMP default). Outputs do
  // not depend on it.
  int threads = 0;
  // Seed of every randomised stage (overrides matching.seed and sfm.seed).
  uint64_t seed = 1;

  fusion::FusionOptions fusion;
  terrain::RadarTerrainOptions terrain;
  feature::ExtractorOptions features;
  matching::PairSelectionOptions pairs;
  matching::MatchFlightOptions matching;
  sfm::GnssPriorOptions gnss_priors;
  sfm::IncrementalMapperOptions sfm;
  ortho::TerrainFusionOptions terrain_fusion;
  ortho::OrthoOptions ortho;

  // Without radar (flight folders): the terrain is a horizontal plane this
  // far below the median camera height (the GNSS-derived ground), m (> 0).
  double plane_agl_m = 50.0;
  // terrain_from_sfm: the SfM points grid the DTM only when there are at
  // least this many (else the survey's terrain / plane is used), points.
  int min_sfm_terrain_points = 200;

  // Feature fallback: when the SfM registers fewer than this fraction of the
  // frames and `fallback_features` is another descriptor than `features`,
  // extraction, matching and SfM are redone once with `fallback_features`
  // and the model that registers more frames is kept (report warnings say
  // which). For low-texture imagery where ORB finds too few repeatable
  // corners (seneca's NIR farmland: ORB 2000 registers 30/35, SIFT 4000
  // 34/35, docs/photos.md). 0 = never; in [0, 1]. A survey with
  // precomputed features (a stream's) then extracts and matches every frame
  // with the fallback (its precomputed features and cached pairs are the
  // first descriptor's).
  double feature_fallback_below_registered = 0.95;
  feature::ExtractorOptions fallback_features = DefaultFallbackFeatures();
  static feature::ExtractorOptions DefaultFallbackFeatures();  // SIFT, 4000 per frame

  bool write_ortho = true;        // false: stop after the DTM (no ortho.tif)
  bool write_html_report = true;  // report.html (report/html_report.h) after report.json
  ProgressFn progress;            // may be empty

  // Empty if valid, else what is wrong (names the field).
  std::string Validate() const;
};

struct StageReport {
  std::string name;
  double wall_s = 0;
  double cpu_s = 0;     // process CPU time, all threads
  std::string summary;  // one line
};

struct PipelineReport {
  std::string input;  // input folder
  std::string kind;   // "flight" or "photos"
  std::string output_dir;
  std::vector<StageReport> stages;
  size_t num_frames = 0;
  size_t num_registered = 0;
  size_t num_held_fixed = 0;  // warm-started frames the SfM held at their poses (Survey::hold_fixed_recent_frames)
  size_t num_points3D = 0;
  double reprojection_rmse_px = 0;
  double gnss_residual_rms_m = 0;
  // Added by the implementation (pipeline.cc), all filled by RunSurvey:
  std::string terrain_source;              // "radar", "plane", "none" (matching terrain)
  std::string ortho_terrain;               // what the ortho was draped on, one line
  size_t num_features = 0;                 // keypoints over all frames
  size_t num_pairs = 0;                    // selected image pairs
  size_t num_verified_pairs = 0;           // pairs with a verified relative pose
  size_t num_pairs_reused = 0;             // of num_pairs: taken from Survey::matched_pairs
  size_t num_matches = 0;                  // verified matches over all pairs
  double mean_track_length = 0;            // observations per 3D point
  double attitude_residual_rms_deg = 0;    // SfM attitude vs the fused priors, registered frames
  double prior_position_change_rms_m = 0;  // |SfM - prior| camera centres, registered frames
  bool self_calibrated = false;
  double ortho_coverage = 0;  // covered cells / cells of the ortho grid
  // With a tile cache (options.ortho.tile_cache): ortho tiles copied from it
  // and rendered (0 without one).
  size_t ortho_tiles_reused = 0, ortho_tiles_rendered = 0;
  // The ortho DTM from a survey terrain + SfM points (FuseTerrainWithPoints):
  // points kept, their median height above the terrain, RMS residual
  // before / after the fusion, m. Zero when the DTM came from the points alone.
  size_t terrain_points_kept = 0;
  double terrain_offset_m = 0;
  double terrain_residual_before_m = 0, terrain_residual_after_m = 0;
  // GNSS rows the EKF fused / rejected by its gate (flight surveys).
  int gnss_used = 0, gnss_rejected = 0;
  // Steady-clock time the run started, ns (set by the first stage; the
  // origin of Progress::elapsed_s). Not in the JSON.
  int64_t start_steady_ns = 0;
  double ortho_gsd_m = 0;
  int ortho_epsg = 0;
  int ortho_width = 0, ortho_height = 0;
  double total_wall_s = 0;
  double total_cpu_s = 0;
  std::vector<std::string> warnings;
  std::vector<std::string> outputs;  // files written, relative to output_dir

  std::string ToJson() const;   // report.json
  std::string Summary() const;  // a few lines for the CLI
};

// Reads a flight folder, fuses GNSS/IMU, builds the radar DTM (a plane at
// the ground below the flight when there is no radar). Throws InputError
// (file, line, problem) on bad input, OptionsError on bad options.
Survey LoadFlightSurvey(const std::string& flight_dir, const PipelineOptions& options,
                        PipelineReport* report = nullptr);

// Extraction, matching, SfM, DTM, ortho and report.json into out_dir
// (created if missing). With two or more threads and an ortho to make, the
// ortho's frames are decoded during the SfM on a thread of their own
// (ortho::FramePrefetcher, frame_prefetch.h; the sfm stage then runs on one
// thread fewer); the outputs are the same bytes either way.
PipelineReport RunSurvey(const Survey& survey, const std::string& out_dir, const PipelineOptions& options,
                         PipelineReport report = {});
// The same for a survey the caller gives up: its precomputed_features are
// moved into the matching (no second copy) and freed once the SfM has taken
// their keypoints, so they are not held during the ortho (~100 kB per 1080p
// frame: a stream's Finish()). The other fields are left as they were.
PipelineReport RunSurvey(Survey&& survey, const std::string& out_dir, const PipelineOptions& options,
                         PipelineReport report = {});

// The radar terrain of the "terrain" stage built another way than
// terrain::BuildRadarTerrain over flight.radar's returns (the streaming API's
// provisional passes: a kept grid updated with the latest scans, whose
// returns are mostly in a spill file, not in flight.radar->points). Gets the
// flight's radar (settings and scan records), the fused body pose at a time
// (nullopt outside the trajectory) and the trajectory's end; sets *summary
// (the stage's log line). An empty terrain or one without valid cells falls
// back to the plane, as BuildRadarTerrain's would.
using RadarTerrainFn = std::function<terrain::Terrain(const RadarSensor& radar, const terrain::BodyPoseAt& pose,
                                                      int64_t pose_end_t_ns, std::string* summary)>;

// Stages "fuse" and "terrain" on a flight already in memory (the streaming
// API builds it from the pushed samples; its frames must exist, already
// checked), the radar terrain by `radar_terrain` when given.
// LoadFlightSurvey is stage "read" (ReadFlight) and this.
//
// `fuse`, when given, does the "fuse" stage instead of fusion::FuseFlight
// over all of flight.imu (the streaming API's provisional passes fuse a
// window: fusion::WindowedFusion): one camera prior per frame, the body
// pose at a time (nullopt where there is none) and the trajectory's end.
struct FusedPoses {
  std::vector<fusion::PoseWithCovariance> camera_priors;
  terrain::BodyPoseAt body_pose;
  int64_t end_t_ns = 0;
};
using FuseFn = std::function<FusedPoses(const Flight& flight, const LocalFrame& frame, fusion::FusionReport* report)>;
Survey FlightSurvey(Flight flight, const PipelineOptions& options, PipelineReport* report = nullptr,
                    const RadarTerrainFn& radar_terrain = nullptr, const FuseFn& fuse = nullptr);

// A flight folder (has cam0/) or a folder of geotagged photos
// (photo::LoadPhotoSurvey, or the loader installed below). Throws InputError
// naming the folder when it does not exist or is neither.
PipelineReport Run(const std::string& input_dir, const std::string& out_dir, const PipelineOptions& options);

// Replaces the photo front end for folders without cam0/ (an embedding
// program with its own metadata source, or tests); an empty function
// restores photo::LoadPhotoSurvey. The loader may append stage reports to
// `report`. Thread-safe.
using SurveyLoader = std::function<Survey(const std::string& input_dir, const PipelineOptions& options,
                                          PipelineReport* report)>;
void SetPhotoSurveyLoader(SurveyLoader loader);

// ---- The pieces of RunSurvey, for `orthofuse sfm` and tests ----------------

// Keypoints of every frame and the verified matches of the selected pairs.
struct Observations {
  std::vector<feature::FeatureSet> features;   // features[i]: frame i
  std::vector<matching::PairMatches> matches;  // one per selected pair
};

// Stages "extract" and "match": feature extraction (options.features, the
// survey's extraction width and cam0 mask), pair selection and prior-guided
// matching on the survey's terrain. Appends the stage reports (may be null).
Observations ExtractAndMatch(const Survey& survey, const PipelineOptions& options,
                             PipelineReport* report = nullptr);

struct SparseModel {
  sfm::Reconstruction reconstruction;  // world = survey.frame's ENU
  sfm::MapperSummary summary;
};

// Stage "sfm": sensor priors, initial model, incremental mapper with the
// survey's radar terrain (if any) as height prior. Consumes `observations`
// (the descriptors are freed once the model holds the keypoints).
SparseModel Reconstruct(const Survey& survey, Observations&& observations, const PipelineOptions& options,
                        PipelineReport* report = nullptr);

// world_from_cam of every frame: the SfM estimate where registered, else
// the frame's prior.
// The frames of a warm-started reconstruction that the SfM holds at their
// known poses: a known pose, older than the latest `recent` of num_frames
// frames, no verified pair in `matches` with one of those, and tied across
// strips already (a verified pair more than sequential_window frames apart)
// or older than the latest kHoldFixedMaxFreeFactor x recent frames. (The
// tracks of a held frame can still reach the latest frames through a frame
// that pairs with them: that one is free, the held one a constant of the BA.)
// Why the cross-strip tie: a single straight strip does not fix its roll
// about the flight line (the camera centres leave it free; only the
// attitude priors hold it), the next strip does. A frame held before that
// strip came by would keep its roll error, and hold its neighbours' back
// when the strip does come (300-frame 8-strip sim, recent 36 without this
// rule: ATE 2.6 cm against the batch's 1.3).
constexpr int kHoldFixedMaxFreeFactor = 8;
std::vector<bool> FramesToHoldFixed(size_t num_frames, const std::vector<std::optional<Rigid3d>>& known,
                                    const std::vector<matching::PairMatches>& matches, int recent,
                                    int sequential_window);

std::vector<Rigid3d> FramePoses(const Survey& survey, const sfm::Reconstruction& rec);

// Stage "dtm": the terrain the ortho is draped on (the survey's terrain
// fused with the SfM points, or the points gridded when there is no radar).
// Fills report's ortho_terrain / terrain_* fields and warnings (may be null).
terrain::Terrain OrthoDtm(const Survey& survey, const sfm::Reconstruction& rec,
                          const PipelineOptions& options, PipelineReport* report = nullptr);

// ---- Streaming: the provisional passes of orthofuse::Pipeline -------------
//
// During a flight the streaming API reconstructs the frames so far at fixed
// frame-count checkpoints: fuse + terrain (FlightSurvey), matching of the
// pairs not matched by an earlier pass, SfM warm-started from the previous
// pass, the ortho DTM. The pass gives the poses the next pass (and Finish)
// start from, and those of the frames that have settled fill the ortho tile
// cache. Finish re-matches everything with the final priors.

// How far (image px) a change of a camera prior from `before` to `now` moves
// what the guided matcher predicts: the position change over the ground
// footprint of a pixel (height `height_m` above the ground, focal length
// `focal_px`) plus the rotation change times the focal length. Infinite when
// the height is not positive.
double PriorShiftPx(const Rigid3d& before, const Rigid3d& now, double focal_px, double height_m);

// Where `cache` holds pair (a, b) matched with priors that moved by at most
// `tolerance_px` (PriorShiftPx, at the camera heights above `survey`'s
// ground) to the survey's priors: the cache entry (its matches, resident or
// spilled, from cache.Matches(a, b)); else null. A cache entry matched with
// exactly the survey's priors is what matching the pair now would give
// (MatchFlight seeds every pair by its frames). Reads no spilled matches.
const CachedPairMatches* ReusablePair(const Survey& survey, const PairMatchCache& cache, uint32_t a, uint32_t b,
                                      double tolerance_px);

struct ProvisionalPass {
  std::vector<Rigid3d> world_from_cam;  // per frame: SfM where registered, else the prior
  std::vector<bool> registered;         // per frame
  terrain::Terrain dtm;                 // the ortho DTM of this pass
  sfm::MapperSummary sfm;
  size_t pairs_matched = 0;  // matched by this pass
  size_t pairs_reused = 0;   // from the cache
  // The pairs this pass matched (not taken from the cache), with the priors
  // used: the caller merges them into its cache once it uses the pass (a
  // pass computed but not used must leave no trace in the result).
  PairMatchCache new_pairs;
};

// Fills (*features)[i] (features has one entry per frame) for every frame i
// of `frames` (ascending) with what the extract stage would give: the
// streaming API's spilled features, loaded only when a pass needs them.
using FeatureLoader =
    std::function<void(const std::vector<uint32_t>& frames, std::vector<feature::FeatureSet>* features)>;

// One pass over `survey` (from FlightSurvey, with precomputed_features and
// the previous pass's poses in known_world_from_cam). A selected pair is
// taken from `cache` when ReusablePair allows (survey.match_reuse_tolerance_px),
// else matched now (into the pass's new_pairs). The stages "match", "sfm" and "dtm" are appended to `report`
// (may be null). reconstruct = false: matching only (the pass's poses,
// registered flags and DTM stay empty). Writes no file. Throws like RunSurvey.
// With `load_features`, survey.precomputed_features may be empty: the pass
// loads the features of the frames of the pairs it matches now (and, with
// reconstruct, then those of all frames).
ProvisionalPass RunProvisionalPass(const Survey& survey, const PipelineOptions& options,
                                   const PairMatchCache& cache, PipelineReport* report = nullptr,
                                   bool reconstruct = true, const FeatureLoader& load_features = nullptr);

// Plain progress lines ("[3/9] extract  ...") on `out` (stderr by default):
// the CLI's progress output, behind ProgressFn so that a TTY bar can
// replace it.
ProgressFn PlainProgressPrinter(std::FILE* out = stderr);

}  // namespace pipeline
}  // namespace orthofuse
