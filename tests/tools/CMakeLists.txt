orthofuse_add_test(cli_test SRCS cli_test.cc DEPS orthofuse::sensor opencv_imgcodecs)
target_compile_definitions(cli_test PRIVATE ORTHOFUSE_BIN="$<TARGET_FILE:orthofuse>")
add_dependencies(cli_test orthofuse)
# Progress printer of orthofuse run (issue 9).
orthofuse_add_test(progress_test SRCS progress_test.cc DEPS orthofuse_cli_progress)
