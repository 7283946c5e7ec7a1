// Implemented by the simulator work.
