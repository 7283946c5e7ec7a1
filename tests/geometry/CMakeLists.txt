orthofuse_add_test(geometry_test SRCS geodesy_test.cc rigid3_test.cc DEPS orthofuse::geometry)
