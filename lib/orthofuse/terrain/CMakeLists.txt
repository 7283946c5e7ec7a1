orthofuse_add_library(terrain
  SRCS terrain.cc dtm_grid.cc point_filters.cc radar_terrain.cc dtm_geotiff.cc dtm_evaluation.cc
  PUBLIC_DEPS orthofuse::io orthofuse::sensor orthofuse::geometry orthofuse::util Eigen3::Eigen
  PRIVATE_DEPS OpenMP::OpenMP_CXX)
