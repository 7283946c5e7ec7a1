# The end-to-end pipeline: pipeline::Run on a small rendered flight against
# the truth, and `orthofuse run` on the bundled sample flight.
orthofuse_add_test(pipeline_test
  SRCS pipeline_test.cc
  DEPS orthofuse::pipeline orthofuse::ortho orthofuse::sim orthofuse::io)
orthofuse_add_test(pipeline_cli_test
  SRCS cli_test.cc
  DEPS orthofuse::geometry orthofuse::util)
target_compile_definitions(pipeline_cli_test PRIVATE ORTHOFUSE_BIN="$<TARGET_FILE:orthofuse>")
add_dependencies(pipeline_cli_test orthofuse)
orthofuse_add_test(match_reuse_test
  SRCS match_reuse_test.cc
  DEPS orthofuse::pipeline orthofuse::sensor)
