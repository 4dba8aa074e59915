# Ouster OS1-64 (GEODE beta): the defaults fit.
odometry:
  voxel_size: 0.5
map_factor:
  scan_voxel: 0.4
