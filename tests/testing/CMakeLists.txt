# Shared test helpers: pose matchers and the synthetic-flight helper.
add_library(orthofuse_testing STATIC pose_matchers.cc)
target_include_directories(orthofuse_testing PUBLIC ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR}/lib)
target_compile_definitions(orthofuse_testing PRIVATE ORTHOFUSE_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(orthofuse_testing PUBLIC orthofuse::geometry GTest::gmock GTest::gtest)
