orthofuse_add_test(terrain_test
  SRCS terrain_test.cc point_filters_test.cc dtm_grid_test.cc dtm_geotiff_test.cc
  DEPS orthofuse::terrain)

# Acceptance tests on simulated flights (seconds each).
orthofuse_add_test(terrain_radar_test
  SRCS radar_terrain_test.cc
  DEPS orthofuse::terrain orthofuse::sim OpenMP::OpenMP_CXX)
