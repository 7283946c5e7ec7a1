orthofuse_add_library(util
  SRCS append_file.cc error.cc file.cc log.cc text.cc yaml.cc
  PUBLIC_DEPS Eigen3::Eigen)
