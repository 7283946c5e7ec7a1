add_subdirectory(orthofuse)
if(ORTHOFUSE_BUILD_BENCH)
  add_subdirectory(bench)
endif()
