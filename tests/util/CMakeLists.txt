# tests for util
