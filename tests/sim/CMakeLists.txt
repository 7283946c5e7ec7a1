# tests for sim
orthofuse_add_test(sim_test
  SRCS scene_test.cc simulator_test.cc sensors_test.cc render_test.cc sim_io_test.cc
  DEPS orthofuse_testing_sim orthofuse::sim orthofuse::sensor opencv_imgproc opencv_imgcodecs OpenMP::OpenMP_CXX)

# The 'simulate' subcommand, compiled in (no need to link the whole CLI).
orthofuse_add_test(cmd_simulate_test
  SRCS cmd_simulate_test.cc ${PROJECT_SOURCE_DIR}/tools/orthofuse/cmd_simulate.cc
       ${PROJECT_SOURCE_DIR}/tools/orthofuse/args.cc
  DEPS orthofuse_testing orthofuse::sim orthofuse::sensor)
target_include_directories(cmd_simulate_test PRIVATE ${PROJECT_SOURCE_DIR}/tools/orthofuse)
