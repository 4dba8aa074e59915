"""3D viewer of a run: the prior map, trajectory vs odometry, degeneracy ellipsoids and the
error-coloured assembled map, either recorded to a ``.viser`` file (played back by viser's
prebuilt client) or served live by a viser server.

Heavy imports (viser, open3d) happen inside the modules, so importing the package is cheap.
"""
