orthofuse_add_library(io
  SRCS geotiff.cc
  PUBLIC_DEPS orthofuse::util
  PRIVATE_DEPS TIFF::TIFF ${GEOTIFF_LIBRARY} ${LIBDEFLATE_LIBRARY} OpenMP::OpenMP_CXX)
target_include_directories(orthofuse_io PRIVATE ${GEOTIFF_INCLUDE_DIR})
