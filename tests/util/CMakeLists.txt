orthofuse_add_test(util_test SRCS text_test.cc yaml_test.cc file_test.cc DEPS orthofuse::util)
