orthofuse_add_test(feature_test
  SRCS grid_select_test.cc extractor_test.cc
  DEPS orthofuse::feature opencv_imgcodecs opencv_imgproc)
