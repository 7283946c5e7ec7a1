orthofuse_add_library(feature
  SRCS extractor.cc grid_select.cc
  PUBLIC_DEPS orthofuse::sensor orthofuse::util opencv_core
  PRIVATE_DEPS opencv_features2d opencv_imgproc opencv_imgcodecs OpenMP::OpenMP_CXX)
