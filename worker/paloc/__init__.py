"""PALoc: prior-assisted ground-truth trajectory generation and SLAM evaluation."""

__version__ = "0.1.0"
