orthofuse_add_test(terrain_test
  SRCS terrain_test.cc point_filters_test.cc dtm_grid_test.cc
  DEPS orthofuse::terrain)
