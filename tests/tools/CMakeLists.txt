orthofuse_add_test(cli_test SRCS cli_test.cc DEPS orthofuse::sensor opencv_imgcodecs)
target_compile_definitions(cli_test PRIVATE ORTHOFUSE_BIN="$<TARGET_FILE:orthofuse>")
add_dependencies(cli_test orthofuse)
# Progress printer of orthofuse run (issue 9).
orthofuse_add_test(progress_test SRCS progress_test.cc DEPS orthofuse_cli_progress)
# Static binary of scripts/build_static.sh (issue 9): skipped unless build-static/ has it.
orthofuse_add_test(static_binary_test SRCS static_binary_test.cc DEPS orthofuse::util orthofuse::io)
target_compile_definitions(static_binary_test PRIVATE ORTHOFUSE_BIN="$<TARGET_FILE:orthofuse>"
  ORTHOFUSE_SOURCE="${PROJECT_SOURCE_DIR}")
add_dependencies(static_binary_test orthofuse)
