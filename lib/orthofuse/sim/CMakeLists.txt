orthofuse_add_library(sim
  SRCS simulator.cc
  PUBLIC_DEPS orthofuse::sensor orthofuse::geometry opencv_core
  PRIVATE_DEPS opencv_imgcodecs opencv_imgproc OpenMP::OpenMP_CXX)
