orthofuse_add_test(matching_test
  SRCS descriptor_match_test.cc matcher_test.cc verify_test.cc pair_selection_test.cc match_flight_test.cc
  DEPS orthofuse::matching orthofuse::feature orthofuse::sim OpenMP::OpenMP_CXX)

# The `orthofuse match` command, run as a program on a small simulated flight.
orthofuse_add_test(matching_cli_test SRCS cmd_match_test.cc DEPS orthofuse_testing_sim orthofuse::sim)
target_compile_definitions(matching_cli_test PRIVATE ORTHOFUSE_BIN="$<TARGET_FILE:orthofuse>")
add_dependencies(matching_cli_test orthofuse)
