# Shared test helpers: pose matchers and the synthetic-flight helper.
add_library(orthofuse_testing STATIC pose_matchers.cc)
target_include_directories(orthofuse_testing PUBLIC ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/lib)
target_compile_definitions(orthofuse_testing PRIVATE ORTHOFUSE_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(orthofuse_testing PUBLIC orthofuse::geometry GTest::gmock GTest::gtest)

# Small simulated flights (testing/synthetic_flight.h); tests opt in with
# DEPS orthofuse_testing_sim so that the others do not build the simulator.
add_library(orthofuse_testing_sim STATIC synthetic_flight.cc)
target_link_libraries(orthofuse_testing_sim PUBLIC orthofuse_testing orthofuse::sim opencv_core)
