orthofuse_add_library(sim
  SRCS scene.cc trajectory.cc sensors.cc simulator.cc render.cc sim_io.cc
  PUBLIC_DEPS orthofuse::sensor orthofuse::geometry opencv_core
  PRIVATE_DEPS opencv_imgcodecs opencv_imgproc OpenMP::OpenMP_CXX)
