# orthofuse flight, format version 1
name: "sim_road_seed7"
origin: {latitude: 45.05, longitude: 7.6, height: 260}
notes: "synthetic flight (orthofuse simulate): scene road, seed 7, 24 frames, 2 strips, GNSS rtk"
