orthofuse_add_test(photo_test SRCS photo_survey_test.cc
  DEPS orthofuse::pipeline orthofuse::photo orthofuse::matching orthofuse::feature opencv_imgcodecs opencv_core PkgConfig::EXIV2)
