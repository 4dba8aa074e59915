# Velodyne VLP-16: sparse rings, keep more points and a finer odometry voxel.
odometry:
  voxel_size: 0.3
map_factor:
  scan_voxel: 0.25
  min_inliers: 60
input:
  min_points: 100
  max_range: 60.0
