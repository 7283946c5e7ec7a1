# tests for terrain
