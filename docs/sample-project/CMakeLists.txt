# A consumer of the installed orthofuse package (docs/api.md):
#   cmake --install build --prefix /opt/orthofuse
#   cmake -S docs/sample-project -B sample-build -DCMAKE_PREFIX_PATH=/opt/orthofuse
#   cmake --build sample-build && sample-build/orthofuse_sample FLIGHT OUT
# scripts/build_sample_project.sh does all of it (and CI runs it: ctest -R sample_project).
cmake_minimum_required(VERSION 3.16)
project(orthofuse_sample LANGUAGES C CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(orthofuse 0.1 REQUIRED)

# C++: the Pipeline facade, batch and streaming.
add_executable(orthofuse_sample main.cc)
target_link_libraries(orthofuse_sample PRIVATE orthofuse::orthofuse)

# C: the same library through orthofuse_c.h.
add_executable(orthofuse_sample_c main_c.c)
set_target_properties(orthofuse_sample_c PROPERTIES C_STANDARD 11)
target_link_libraries(orthofuse_sample_c PRIVATE orthofuse::orthofuse)
