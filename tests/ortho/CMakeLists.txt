# tests for ortho
