orthofuse_add_library(fusion
  SRCS ekf.cc fuse_flight.cc options.cc priors.cc trajectory.cc windowed_fusion.cc
  PUBLIC_DEPS orthofuse::sensor orthofuse::geometry orthofuse::util Eigen3::Eigen)
