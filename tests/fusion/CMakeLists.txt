orthofuse_add_test(fusion_test SRCS ekf_test.cc fuse_analytic_test.cc
  DEPS orthofuse::fusion)
