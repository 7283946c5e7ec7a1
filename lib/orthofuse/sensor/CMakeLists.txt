orthofuse_add_library(sensor
  SRCS camera.cc flight.cc flight_io.cc image_header.cc photo_metadata.cc
  PUBLIC_DEPS orthofuse::geometry orthofuse::util
  PRIVATE_DEPS opencv_imgcodecs opencv_core PkgConfig::EXIV2)
