# tests for sfm
