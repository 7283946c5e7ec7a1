# The public API: C++ facade tests (gtest), the C API test program (compiled
# as C11, no gtest), and the installed-package consumer (scripts/build_sample_project.sh).
orthofuse_add_test(api_test
  SRCS api_test.cc
  DEPS orthofuse::orthofuse orthofuse_testing_sim orthofuse::ortho orthofuse::io orthofuse::sensor opencv_core
       opencv_imgcodecs)
if(TARGET orthofuse_pipeline)
  target_compile_definitions(api_test PRIVATE ORTHOFUSE_API_HAVE_PIPELINE=1)
  orthofuse_add_test(api_stream_test
    SRCS stream_test.cc
    DEPS orthofuse::orthofuse orthofuse_testing_sim orthofuse::ortho orthofuse::io orthofuse::sensor orthofuse::feature)
  orthofuse_add_test(api_pair_spill_test
    SRCS pair_spill_test.cc
    DEPS orthofuse::orthofuse orthofuse::matching orthofuse::sensor)
endif()
orthofuse_add_test(api_radar_store_test
  SRCS radar_store_test.cc
  DEPS orthofuse::orthofuse orthofuse_testing_sim orthofuse::sensor)
orthofuse_add_test(api_imu_store_test
  SRCS imu_store_test.cc
  DEPS orthofuse::orthofuse orthofuse_testing_sim orthofuse::sensor)
orthofuse_add_test(api_preview_test
  SRCS preview_test.cc
  DEPS orthofuse::orthofuse orthofuse_testing_sim orthofuse::ortho orthofuse::io orthofuse::sensor
       orthofuse::fusion orthofuse::terrain)

add_executable(c_api_test c_api_test.c)
set_target_properties(c_api_test PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(c_api_test PRIVATE -Wall -Wextra -pedantic)
target_link_libraries(c_api_test PRIVATE orthofuse::orthofuse)
if(TARGET orthofuse_pipeline)
  target_compile_definitions(c_api_test PRIVATE ORTHOFUSE_API_HAVE_PIPELINE=1)
endif()
add_test(NAME c_api_test
  COMMAND c_api_test ${PROJECT_SOURCE_DIR}/data_samples/road24/flight ${CMAKE_CURRENT_BINARY_DIR}/c_api_test_out)
set_tests_properties(c_api_test PROPERTIES TIMEOUT 300)

# The installed-package consumer: install this build into a temp prefix, build
# docs/sample-project with find_package(orthofuse), run it on the sample flight.
if(TARGET orthofuse_pipeline)
  add_test(NAME sample_project
    COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/build_sample_project.sh ${PROJECT_BINARY_DIR}
            ${CMAKE_CURRENT_BINARY_DIR}/sample_project)
  set_tests_properties(sample_project PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
endif()
