orthofuse_add_test(sensor_test SRCS camera_test.cc flight_io_test.cc
  DEPS orthofuse::sensor opencv_imgcodecs opencv_core)
orthofuse_add_test(photo_metadata_test SRCS photo_metadata_test.cc
  DEPS orthofuse::sensor opencv_imgcodecs opencv_core PkgConfig::EXIV2)
