# report: report.html of an output folder (charts, thumbnails, JSON reader).
orthofuse_add_library(report
  SRCS json.cc charts.cc html_report.cc
  PUBLIC_DEPS orthofuse::util
  PRIVATE_DEPS orthofuse::ortho orthofuse::io orthofuse::geometry opencv_core opencv_imgproc opencv_imgcodecs)
