# SfM tests: a shared scene helper (simulated flight + synthetic observations
# + fused priors) and one executable for the module.
add_library(orthofuse_sfm_test_scene STATIC sfm_test_scene.cc)
target_include_directories(orthofuse_sfm_test_scene PUBLIC ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(orthofuse_sfm_test_scene PUBLIC orthofuse::sfm orthofuse::sim
  orthofuse::fusion)

orthofuse_add_test(sfm_test
  SRCS absolute_pose_test.cc bundle_adjustment_test.cc cost_functions_test.cc incremental_mapper_test.cc
       reconstruction_io_test.cc reconstruction_test.cc sensor_priors_test.cc terrain_prior_test.cc
       track_builder_test.cc triangulation_test.cc warm_start_test.cc
  DEPS orthofuse_sfm_test_scene orthofuse::sfm orthofuse::ortho Ceres::ceres)

# The `orthofuse sfm` command, run as a program.
orthofuse_add_test(sfm_cli_test SRCS cmd_sfm_test.cc DEPS orthofuse::sim orthofuse::util)
target_compile_definitions(sfm_cli_test PRIVATE ORTHOFUSE_BIN="$<TARGET_FILE:orthofuse>")
add_dependencies(sfm_cli_test orthofuse)

# The mapper on real matches of rendered frames (extraction, guided matching,
# radar DTM): a separate executable, so the rendering fixture is built once
# per test binary and the synthetic tests stay light.
add_library(orthofuse_sfm_rendered_scene STATIC rendered_scene.cc)
target_include_directories(orthofuse_sfm_rendered_scene PUBLIC ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(orthofuse_sfm_rendered_scene PUBLIC orthofuse::sfm orthofuse::sim orthofuse::fusion
  orthofuse::matching orthofuse::feature orthofuse::terrain)
orthofuse_add_test(sfm_real_matches_test
  SRCS real_matches_test.cc
  DEPS orthofuse_sfm_rendered_scene orthofuse_sfm_test_scene orthofuse::sfm orthofuse::util)
