# photo: a folder of geotagged drone photos (EXIF / XMP priors, no radar) as
# a pipeline::Survey. Sits between ortho and pipeline: it fills the Survey
# struct of pipeline/pipeline.h (header only here) and pipeline::Run calls it.
orthofuse_add_library(photo
  SRCS photo_survey.cc half_turn_check.cc
  PUBLIC_DEPS orthofuse::ortho orthofuse::sfm orthofuse::matching orthofuse::feature orthofuse::terrain
              orthofuse::fusion orthofuse::sensor orthofuse::geometry orthofuse::util Eigen3::Eigen
  PRIVATE_DEPS opencv_imgcodecs opencv_core)
