# Livox (Avia / Mid-360): non-repetitive pattern, small FoV; per-point times are exact.
odometry:
  voxel_size: 0.3
  initial_threshold: 1.0
map_factor:
  scan_voxel: 0.25
  s_thres: 0.05
input:
  min_points: 100
