orthofuse_add_library(matching
  SRCS descriptor_match.cc matcher.cc verify.cc pair_selection.cc match_flight.cc
  PUBLIC_DEPS orthofuse::feature orthofuse::terrain orthofuse::sensor orthofuse::geometry orthofuse::util
              Eigen3::Eigen
  PRIVATE_DEPS opencv_core opencv_flann opencv_calib3d OpenMP::OpenMP_CXX)
