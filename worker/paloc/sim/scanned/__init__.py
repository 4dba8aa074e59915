"""Scanned worlds: a simulated world whose surfaces are a mesh of a real point cloud.

``source`` reads and crops the real points, ``mesh`` meshes them (screened Poisson),
``mesh_cache`` keeps the mesh on disk, ``tiles`` cuts it into scene parts, ``ground`` finds the
walking surface under a point, ``route`` chooses a closed loop in the free space around the
scanner, ``moved`` places an optional car that the map does not have, and ``world`` puts them
together for ``simulate_sequence`` (``SimConfig(world="scanned", scan_map=PATH)``).
"""
