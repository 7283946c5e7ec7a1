// Reading and writing flight folders (docs/flight_format.md).
#pragma once

#include <string>

#include "orthofuse/sensor/flight.h"

namespace orthofuse {

struct FlightReadOptions {
  // Check that every frame named in cam0/data.csv exists and that its image
  // header is readable with the declared resolution (cheap: headers only).
  bool check_frames = true;
};

// Reads a flight folder. Throws InputError naming the file, line and
// problem for anything in the spec's "must reject" list. Optional sensors
// (radar0, heading) may be absent: the reader records what the pipeline
// falls back to in flight.warnings.
Flight ReadFlight(const std::string& dir, const FlightReadOptions& options = {});

// Writes flight.yaml and the sensor folders (sensor.yaml + data.csv) of
// `flight` into dir. Frame images are not written (the caller owns them).
// Each file is written atomically.
void WriteFlight(const Flight& flight, const std::string& dir);

}  // namespace orthofuse
