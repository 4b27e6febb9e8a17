# A 10 m x 10 m walled arena for examples/foraging-arena.toml (ROS map_server format)
image: arena.pgm
resolution: 0.05
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
