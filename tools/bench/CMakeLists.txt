# Benchmarks: programs that print figures (never run by ctest).
add_executable(reader_bench reader_bench.cc)
target_link_libraries(reader_bench PRIVATE orthofuse::sensor opencv_imgcodecs)
add_executable(match_bench match_bench.cc)
target_link_libraries(match_bench PRIVATE orthofuse::matching orthofuse::feature orthofuse::fusion orthofuse::terrain
  orthofuse::sim orthofuse::sensor OpenMP::OpenMP_CXX)
