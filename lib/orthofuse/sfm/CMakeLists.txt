# Tracks, sequential incremental mapper, cost functions and bundle adjustment,
# and the synthetic observations of the tests, benchmarks and `orthofuse sfm
# --synthetic-observations` (synthetic.h: camera model + height function
# only, no simulator dependency).
orthofuse_add_library(sfm
  SRCS absolute_pose.cc bundle_adjustment.cc incremental_mapper.cc reconstruction.cc reconstruction_io.cc
       sensor_priors.cc synthetic.cc terrain_prior.cc track_builder.cc triangulation.cc
  PUBLIC_DEPS orthofuse::matching orthofuse::feature orthofuse::fusion orthofuse::sensor orthofuse::geometry
              orthofuse::util Eigen3::Eigen
  PRIVATE_DEPS Ceres::ceres OpenMP::OpenMP_CXX)
