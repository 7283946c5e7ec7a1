# tests for sensor
