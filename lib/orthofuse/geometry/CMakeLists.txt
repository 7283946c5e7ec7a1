orthofuse_add_library(geometry
  SRCS geodesy.cc rigid3.cc
  PUBLIC_DEPS orthofuse::util Eigen3::Eigen
  PRIVATE_DEPS ${GeographicLib_LIBRARIES})
target_include_directories(orthofuse_geometry PRIVATE ${GeographicLib_INCLUDE_DIRS})
