# tests for matching
