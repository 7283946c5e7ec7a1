# Benchmarks: programs that print figures (never run by ctest).
add_executable(reader_bench reader_bench.cc)
target_link_libraries(reader_bench PRIVATE orthofuse::sensor opencv_imgcodecs)

# Simulator: Simulate() and RenderFrame() timings.
add_executable(sim_bench sim_bench.cc)
target_link_libraries(sim_bench PRIVATE orthofuse::sim OpenMP::OpenMP_CXX)

# GNSS/IMU fusion: FuseFlight timings and accuracy against the simulator truth.
add_executable(fusion_bench fusion_bench.cc)
target_link_libraries(fusion_bench PRIVATE orthofuse::fusion orthofuse::sim)

# Radar DTM: seconds per stage and accuracy against the simulator's truth.
add_executable(terrain_bench terrain_bench.cc)
target_link_libraries(terrain_bench PRIVATE orthofuse::terrain orthofuse::sim)

# Orthophoto generation speed.
add_executable(ortho_bench ortho_bench.cc)
target_link_libraries(ortho_bench PRIVATE orthofuse::ortho orthofuse::sim orthofuse::terrain
  orthofuse::sensor OpenMP::OpenMP_CXX)

# SfM mapper + BA speed on synthetic observations (sfm module).
add_executable(sfm_bench sfm_bench.cc)
target_link_libraries(sfm_bench PRIVATE orthofuse::sfm orthofuse::sim orthofuse::fusion)

# Feature matching: guided vs unguided (work in progress, issue 5).
add_executable(match_bench match_bench.cc)
target_link_libraries(match_bench PRIVATE orthofuse::matching orthofuse::feature orthofuse::fusion orthofuse::terrain
  orthofuse::sim orthofuse::sensor OpenMP::OpenMP_CXX)

# Public API streaming: last frame -> Finish() latency vs a batch Run() (issue 9).
add_executable(api_stream_bench api_stream_bench.cc)
target_link_libraries(api_stream_bench PRIVATE orthofuse::orthofuse orthofuse::sensor orthofuse::util)

# End to end: pipeline::Run on the 84-frame 1080p road flight, stage breakdown + accuracy.
add_executable(run_bench run_bench.cc)
target_link_libraries(run_bench PRIVATE orthofuse::pipeline orthofuse::ortho orthofuse::sim orthofuse::io
  OpenMP::OpenMP_CXX)

# sfm_bench --flight: real features and guided matches of a flight on disk.
target_link_libraries(sfm_bench PRIVATE orthofuse::matching orthofuse::feature orthofuse::terrain orthofuse::sensor)

# The paper's Tables 2-4 (matching variants -> mapper -> ATE -> orthophoto) on a simulated
# flight folder, and the COLMAP side-by-side helpers (issue 10; tools/bench/run_paper_tables.sh).
add_executable(paper_bench paper_bench.cc)
target_link_libraries(paper_bench PRIVATE orthofuse::sfm orthofuse::ortho orthofuse::matching orthofuse::feature
  orthofuse::fusion orthofuse::terrain orthofuse::sim orthofuse::sensor OpenMP::OpenMP_CXX)
target_link_libraries(api_stream_bench PRIVATE orthofuse::ortho orthofuse::io)
# match_bench's check of the unguided baselines against cv::BFMatcher / cv::FlannBasedMatcher.
target_link_libraries(match_bench PRIVATE opencv_features2d opencv_flann opencv_core)

# Two builds of `orthofuse run` alternated on one input: stage walls, peak RSS, same-bytes check.
add_executable(cli_compare_bench cli_compare_bench.cc)
target_link_libraries(cli_compare_bench PRIVATE orthofuse::report orthofuse::util)
