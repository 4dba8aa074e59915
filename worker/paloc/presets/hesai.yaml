# Hesai Pandar (XT32 / QT64 class): 32 rings, middle ground.
odometry:
  voxel_size: 0.4
map_factor:
  scan_voxel: 0.3
