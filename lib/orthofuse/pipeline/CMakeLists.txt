# pipeline: the end-to-end run (flight folder -> survey -> extraction,
# matching, SfM, DTM, ortho, report), on top of every other module.
orthofuse_add_library(pipeline
  SRCS pipeline.cc
  PUBLIC_DEPS orthofuse::photo orthofuse::ortho orthofuse::sfm orthofuse::matching orthofuse::feature orthofuse::terrain
              orthofuse::fusion orthofuse::sensor orthofuse::geometry orthofuse::util Eigen3::Eigen
  PRIVATE_DEPS orthofuse::report OpenMP::OpenMP_CXX)
