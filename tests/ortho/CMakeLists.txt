# One executable for the tests that share the rendered small flight
# (ortho_fixture.h), one per file for the others.
orthofuse_add_test(ortho_orthophoto_test
  SRCS orthophoto_test.cc illumination_test.cc evaluate_test.cc tile_cache_test.cc
  DEPS orthofuse::ortho orthofuse::sim orthofuse::terrain opencv_core opencv_imgproc)
orthofuse_add_test(ortho_map_projection_test
  SRCS map_projection_test.cc
  DEPS orthofuse::ortho)
orthofuse_add_test(ortho_terrain_test
  SRCS ortho_terrain_test.cc
  DEPS orthofuse::ortho orthofuse::terrain orthofuse::sim)
orthofuse_add_test(ortho_tum_test
  SRCS tum_test.cc
  DEPS orthofuse::ortho)
orthofuse_add_test(ortho_frame_image_test
  SRCS frame_image_test.cc
  DEPS orthofuse::ortho opencv_core opencv_imgcodecs)
orthofuse_add_test(ortho_cli_test
  SRCS cli_test.cc
  DEPS orthofuse::ortho orthofuse::sim)
target_compile_definitions(ortho_cli_test PRIVATE ORTHOFUSE_BIN="$<TARGET_FILE:orthofuse>")
add_dependencies(ortho_cli_test orthofuse)
orthofuse_add_test(ortho_block_projection_test
  SRCS block_projection_test.cc
  DEPS orthofuse::ortho orthofuse::terrain)
orthofuse_add_test(ortho_frame_prefetch_test
  SRCS frame_prefetch_test.cc
  DEPS orthofuse::ortho opencv_core opencv_imgcodecs)
