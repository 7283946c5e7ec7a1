# tests for feature
