orthofuse_add_library(util
  SRCS error.cc file.cc log.cc text.cc yaml.cc
  PUBLIC_DEPS Eigen3::Eigen)
