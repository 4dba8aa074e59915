# Ouster OS1-128 (FusionPortable handheld): dense scans, register on fewer points.
odometry:
  voxel_size: 0.5
map_factor:
  scan_voxel: 0.5
input:
  max_range: 80.0
