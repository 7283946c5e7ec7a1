add_executable(orthofuse
  main.cc args.cc
  cmd_simulate.cc cmd_info.cc cmd_fuse.cc cmd_terrain.cc)
target_compile_definitions(orthofuse PRIVATE ORTHOFUSE_VERSION="${PROJECT_VERSION}")
target_link_libraries(orthofuse PRIVATE
  orthofuse::sim orthofuse::sensor orthofuse::fusion orthofuse::terrain orthofuse::io)
target_compile_options(orthofuse PRIVATE -Wall -Wextra)
