orthofuse_add_test(matching_test
  SRCS descriptor_match_test.cc matcher_test.cc verify_test.cc pair_selection_test.cc match_flight_test.cc
  DEPS orthofuse::matching orthofuse::feature orthofuse::sim OpenMP::OpenMP_CXX)
