# Benchmarks: programs that print figures (never run by ctest).
add_executable(reader_bench reader_bench.cc)
target_link_libraries(reader_bench PRIVATE orthofuse::sensor opencv_imgcodecs)
add_executable(fusion_bench fusion_bench.cc)
target_link_libraries(fusion_bench PRIVATE orthofuse::fusion orthofuse::sim)
add_executable(terrain_bench terrain_bench.cc)
target_link_libraries(terrain_bench PRIVATE orthofuse::terrain orthofuse::sim)
