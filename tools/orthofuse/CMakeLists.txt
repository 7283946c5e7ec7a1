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
