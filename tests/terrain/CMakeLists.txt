orthofuse_add_test(terrain_test
  SRCS terrain_test.cc point_filters_test.cc dtm_grid_test.cc dtm_geotiff_test.cc
  DEPS orthofuse::terrain)

# Acceptance tests on simulated flights (seconds each).
orthofuse_add_test(terrain_radar_test
  SRCS radar_terrain_test.cc
  DEPS orthofuse::terrain orthofuse::sim OpenMP::OpenMP_CXX)

# The orthofuse terrain command end to end (simulated flight on disk, EKF poses).
orthofuse_add_test(terrain_cli_test
  SRCS terrain_cli_test.cc
  DEPS orthofuse::terrain orthofuse::sim orthofuse::sensor)
target_compile_definitions(terrain_cli_test PRIVATE ORTHOFUSE_BIN="$<TARGET_FILE:orthofuse>")
add_dependencies(terrain_cli_test orthofuse)
