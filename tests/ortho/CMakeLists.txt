orthofuse_add_test(ortho_orthophoto_test
  SRCS orthophoto_test.cc
  DEPS orthofuse::ortho orthofuse::sim opencv_core)
orthofuse_add_test(ortho_map_projection_test
  SRCS map_projection_test.cc
  DEPS orthofuse::ortho)
