# Benchmarks: programs that print figures (never run by ctest).
add_executable(reader_bench reader_bench.cc)
target_link_libraries(reader_bench PRIVATE orthofuse::sensor opencv_imgcodecs)
# SfM mapper + BA speed on synthetic observations (sfm module).
add_executable(sfm_bench sfm_bench.cc)
target_link_libraries(sfm_bench PRIVATE orthofuse::sfm orthofuse::sfm_synthetic orthofuse::sim orthofuse::fusion)
