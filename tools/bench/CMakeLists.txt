# Benchmarks: programs that print figures (never run by ctest).
add_executable(reader_bench reader_bench.cc)
target_link_libraries(reader_bench PRIVATE orthofuse::sensor opencv_imgcodecs)
add_executable(ortho_bench ortho_bench.cc)
target_link_libraries(ortho_bench PRIVATE orthofuse::ortho orthofuse::sim orthofuse::terrain
  orthofuse::sensor OpenMP::OpenMP_CXX)
