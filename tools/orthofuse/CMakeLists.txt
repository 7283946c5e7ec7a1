add_executable(orthofuse
  main.cc args.cc
  cmd_simulate.cc cmd_info.cc cmd_fuse.cc cmd_terrain.cc cmd_match.cc cmd_sfm.cc cmd_ortho.cc cmd_evaluate.cc)
target_compile_definitions(orthofuse PRIVATE ORTHOFUSE_VERSION="${PROJECT_VERSION}")
target_link_libraries(orthofuse PRIVATE
  orthofuse::sim orthofuse::sensor orthofuse::fusion orthofuse::terrain orthofuse::io
  orthofuse::feature orthofuse::matching orthofuse::sfm orthofuse::ortho)
target_compile_options(orthofuse PRIVATE -Wall -Wextra)
# orthofuse run: the end-to-end pipeline.
target_sources(orthofuse PRIVATE cmd_run.cc)
target_link_libraries(orthofuse PRIVATE orthofuse::pipeline)
# report (issue 9): orthofuse report OUT
target_sources(orthofuse PRIVATE cmd_report.cc)
target_link_libraries(orthofuse PRIVATE orthofuse::report)
# Progress printer of orthofuse run (issue 9): a library so tests/tools/progress_test links it.
add_library(orthofuse_cli_progress STATIC progress.cc)
target_include_directories(orthofuse_cli_progress PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(orthofuse_cli_progress PUBLIC orthofuse::pipeline)
target_compile_options(orthofuse_cli_progress PRIVATE -Wall -Wextra)
target_link_libraries(orthofuse PRIVATE orthofuse_cli_progress)
