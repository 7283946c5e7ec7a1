# SfM tests: a shared scene helper (simulated flight + synthetic observations
# + fused priors) and one executable for the module.
add_library(orthofuse_sfm_test_scene STATIC sfm_test_scene.cc)
target_include_directories(orthofuse_sfm_test_scene PUBLIC ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(orthofuse_sfm_test_scene PUBLIC orthofuse::sfm orthofuse::sfm_synthetic orthofuse::sim
  orthofuse::fusion)

orthofuse_add_test(sfm_test
  SRCS absolute_pose_test.cc bundle_adjustment_test.cc cost_functions_test.cc incremental_mapper_test.cc
       reconstruction_io_test.cc reconstruction_test.cc sensor_priors_test.cc terrain_prior_test.cc
       track_builder_test.cc triangulation_test.cc
  DEPS orthofuse_sfm_test_scene orthofuse::sfm Ceres::ceres)
