orthofuse_add_test(matching_test
  SRCS descriptor_match_test.cc matcher_test.cc
  DEPS orthofuse::matching)
