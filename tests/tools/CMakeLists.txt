orthofuse_add_test(cli_test SRCS cli_test.cc DEPS orthofuse::sensor opencv_imgcodecs)
target_compile_definitions(cli_test PRIVATE ORTHOFUSE_BIN="$<TARGET_FILE:orthofuse>")
add_dependencies(cli_test orthofuse)
