orthofuse_add_test(photo_test SRCS photo_survey_test.cc
  DEPS orthofuse::photo orthofuse::matching orthofuse::feature opencv_imgcodecs opencv_core PkgConfig::EXIV2)
