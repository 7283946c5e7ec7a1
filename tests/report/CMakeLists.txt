orthofuse_add_test(report_charts_test SRCS json_test.cc charts_test.cc DEPS orthofuse::report)
orthofuse_add_test(html_report_test SRCS html_report_test.cc
  DEPS orthofuse::report orthofuse::ortho orthofuse::io opencv_core opencv_imgproc opencv_imgcodecs)
target_compile_definitions(html_report_test PRIVATE ORTHOFUSE_BIN="$<TARGET_FILE:orthofuse>")
add_dependencies(html_report_test orthofuse)
