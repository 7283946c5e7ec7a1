orthofuse_add_test(fusion_test SRCS ekf_test.cc fuse_analytic_test.cc fuse_flight_test.cc priors_test.cc
  fuse_window_test.cc
  DEPS orthofuse::fusion orthofuse::sim)
orthofuse_add_test(fusion_cli_test SRCS cmd_fuse_test.cc DEPS orthofuse::fusion orthofuse::sim orthofuse::sensor)
target_compile_definitions(fusion_cli_test PRIVATE ORTHOFUSE_BIN="$<TARGET_FILE:orthofuse>")
add_dependencies(fusion_cli_test orthofuse)
