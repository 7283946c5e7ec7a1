orthofuse_add_test(io_geotiff_test
  SRCS geotiff_test.cc
  DEPS orthofuse::io TIFF::TIFF)
