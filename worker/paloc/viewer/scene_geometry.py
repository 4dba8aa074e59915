"""What a run's scene draws, as arrays: line segments, animation steps, marker sizes and counts,
weak-direction arrows and the ground grid.

These are plain numpy functions of the run and its positions, apart from the viser nodes that
``scene`` makes of them, so they can be read and tested without a server.
"""

from __future__ import annotations

import numpy as np

from paloc.viewer import palette
from paloc.viewer.ellipsoids import evenly
from paloc.viewer.run_outputs import RunOutputs


def polyline(points: np.ndarray) -> np.ndarray:
    """(N, 3) vertices -> (N-1, 2, 3) float32 segments for ``add_line_segments``."""
    p = np.asarray(points, dtype=np.float32)
    return np.stack([p[:-1], p[1:]], axis=1)


def merged_lines(
    vertices: np.ndarray, colors: np.ndarray, tolerance: float
) -> tuple[np.ndarray, np.ndarray]:
    """A polyline's segments ((N-1, 2, 3) ``colors``, one per vertex pair) with each run of one
    colour simplified to the vertices that keep it within ``tolerance`` (m) of the original
    (Douglas-Peucker): software WebGL draws a thick line per segment with its width added at
    both ends, so 600 short segments cost 20 ms more per redraw than 60 long ones. Returns
    (M, 2, 3) float32 segments and their (M, 2, 3) colours; every kept endpoint is one of
    ``vertices`` and a run's colour never spreads into its neighbours."""
    v = np.asarray(vertices, dtype=np.float64)
    if len(v) < 2:
        return np.zeros((0, 2, 3), np.float32), np.zeros((0, 2, 3), np.uint8)
    first = colors[:, 0]
    change = np.flatnonzero((first[1:] != first[:-1]).any(axis=1)) + 1
    bounds = np.r_[0, change, len(first)]  # segment runs [bounds[i], bounds[i+1])
    keep = np.zeros(len(v), bool)
    keep[bounds] = True  # run ends: the colour changes exactly where it did
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        _douglas_peucker(v, int(a), int(b), tolerance, keep)
    kept = np.flatnonzero(keep)
    segments = np.stack([v[kept[:-1]], v[kept[1:]]], axis=1).astype(np.float32)
    return segments, colors[kept[:-1]]


def _douglas_peucker(v: np.ndarray, a: int, b: int, tol: float, keep: np.ndarray) -> None:
    """Mark in ``keep`` the vertices of v[a..b] that hold the chain within ``tol``."""
    stack = [(a, b)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        chord = v[j] - v[i]
        rel = v[i + 1 : j] - v[i]
        length = np.linalg.norm(chord)
        if length > 1e-12:
            dist = np.linalg.norm(np.cross(rel, chord / length), axis=1)
        else:
            dist = np.linalg.norm(rel, axis=1)
        worst = int(np.argmax(dist))
        if dist[worst] > tol:
            m = i + 1 + worst
            keep[m] = True
            stack += [(i, m), (m, j)]


def step_frames(n: int, max_steps: int) -> np.ndarray:
    """Pose indices where animation steps end, 0 first and n-1 last (at most max_steps + 1)."""
    return np.unique(np.linspace(0, n - 1, max(1, min(max_steps, n - 1)) + 1).round().astype(int))


def prefix_blocks(done: int) -> list[tuple[int, int]]:
    """(start, size) blocks of steps tiling steps [0, done), largest first, each aligned to its
    own power-of-two size: the binary digits of ``done``, so at most log2(done) + 1 blocks."""
    blocks, start = [], 0
    for level in range(int(done).bit_length() - 1, -1, -1):
        if done >> level & 1:
            blocks.append((start, 1 << level))
            start += 1 << level
    return blocks


def step_blocks(steps: int) -> list[tuple[int, int]]:
    """Every block that a prefix of ``steps`` steps is drawn with (``prefix_blocks``)."""
    return sorted({b for done in range(1, steps + 1) for b in prefix_blocks(done)})


def scene_unit(positions: np.ndarray) -> float:
    """A length (m) for marker sizes: about 1 % of the trajectory's extent."""
    diag = float(np.linalg.norm(np.ptp(positions, axis=0)))
    return float(np.clip(diag / 100.0, 0.05, 2.0))


def path_spread(positions: np.ndarray):
    """count(spacing): how many markers fit along the path ``spacing`` metres apart (>= 2)."""
    length = float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())
    return lambda spacing: max(2, int(length / spacing))


def point_spacing(points: np.ndarray | None, sample: int = 2000) -> float:
    """Median nearest-neighbour distance of a sample of ``points`` (m); 0.03 without."""
    if points is None or len(points) < 2:
        return 0.03
    from scipy.spatial import cKDTree

    pick = points[np.linspace(0, len(points) - 1, min(sample, len(points))).astype(int)]
    d, _ = cKDTree(points).query(pick, k=2)
    return float(np.median(d[:, 1]))


MAP_POINT_SIZE = (0.01, 0.05)  # m: the smallest map point, and the largest on a near view
POINT_PER_VIEW_METRE = 0.0025  # m of point per m from the camera: ~2.7 px on a 1000 px view


def map_point_size(
    voxel: float, points: np.ndarray | None = None, view_distance: float | None = None
) -> float:
    """Map points 40 % of the spacing they stand for (the voxel, or the points' own spacing
    when they were not downsampled): surfaces read as surfaces and the points do not merge
    into a wash. Software WebGL pays per point, not per pixel (docs/viewer.md), so a sparse
    level of detail seen from afar (``view_distance``, m from the starting camera to what it
    looks at) gets larger points rather than more of them: up to about 2.7 px there, and
    never more than 5 cm on a view nearer than 20 m, where a larger point is a blot."""
    spacing = voxel if voxel > 0 else point_spacing(points)
    largest = max(MAP_POINT_SIZE[1], POINT_PER_VIEW_METRE * (view_distance or 0.0))
    return float(np.clip(0.4 * spacing, MAP_POINT_SIZE[0], largest))


def errors_of(shown: np.ndarray, points: np.ndarray, errors: np.ndarray) -> np.ndarray:
    """The errors of ``points`` carried to their downsampled ``shown`` points (nearest)."""
    if len(shown) == len(points):
        return errors
    from scipy.spatial import cKDTree

    _, idx = cKDTree(points).query(shown, k=1, workers=1)
    return errors[idx]


def segment_colors(pose_colors: np.ndarray) -> np.ndarray:
    """(N, 3) per pose -> (N-1, 2, 3) per segment: a segment takes the colour of the pose it
    leads to, so a bridged stretch is coloured from its first bridged frame. In the values
    the client needs to show them (``palette.for_lines``)."""
    return np.repeat(palette.for_lines(pose_colors[1:])[:, None], 2, axis=1)


def weak_arrows(run: RunOutputs, length: float, max_count: int) -> tuple[np.ndarray, np.ndarray]:
    """Double arrows along each flagged (weak) body axis of up to ``max_count`` degenerate
    frames: ((M, 2, 3) start/end in the run's coordinates, (M,) frame index)."""
    from scipy.spatial.transform import Rotation

    flagged = run.diagnostics.flagged
    idx = evenly(np.flatnonzero([bool(f) for f in flagged]), max_count)
    if not len(idx):
        return np.zeros((0, 2, 3)), idx
    rot = Rotation.from_quat(run.trajectory.quaternions[idx]).as_matrix()
    starts, ends, frames = [], [], []
    for j, k in enumerate(idx):
        for axis in sorted(set(str(flagged[k])) & set("xyz")):
            d = rot[j][:, "xyz".index(axis)] * length
            p = run.trajectory.positions[k]
            starts += [p, p]
            ends += [p + d, p - d]
            frames += [k, k]
    return np.stack([np.array(starts), np.array(ends)], axis=1), np.array(frames)


def grid_segments(
    centre: np.ndarray, size: np.ndarray, z: float, cell: float = 1.0, section: float = 10.0
) -> tuple[np.ndarray, np.ndarray]:
    """(cell lines, section lines) as (K, 2, 3) float32 segments of a ``size`` grid at
    height ``z``, lines on multiples of ``cell`` (sections on multiples of ``section``)."""
    lo, hi = centre - size / 2, centre + size / 2
    cells, sections = [], []
    for axis in (0, 1):
        other = 1 - axis
        for v in np.arange(np.ceil(lo[axis] / cell) * cell, hi[axis] + 1e-9, cell):
            a, b = np.zeros(3), np.zeros(3)
            a[axis] = b[axis] = v
            a[other], b[other] = lo[other], hi[other]
            a[2] = b[2] = z
            on_section = abs(v / section - round(v / section)) < 1e-6
            (sections if on_section else cells).append((a, b))

    def pack(lines: list) -> np.ndarray:
        return np.array(lines, np.float32).reshape(-1, 2, 3)

    return pack(cells), pack(sections)


def grid_dots(
    centre: np.ndarray, size: np.ndarray, z: float, cell: float = 1.0, section: float = 10.0
) -> np.ndarray:
    """(K, 3) float32 crossings of the ``cell`` lines of a ``size`` grid at height ``z`` that
    lie on no ``section`` line (those are drawn as lines)."""
    lo, hi = centre - size / 2, centre + size / 2
    axes = [np.arange(np.ceil(lo[i] / cell) * cell, hi[i] + 1e-9, cell) for i in (0, 1)]
    x, y = (a.ravel() for a in np.meshgrid(*axes, indexing="ij"))

    def on_section(v: np.ndarray) -> np.ndarray:
        return np.abs(v / section - np.round(v / section)) < 1e-6

    keep = ~(on_section(x) | on_section(y))
    return np.column_stack([x[keep], y[keep], np.full(int(keep.sum()), z)]).astype(np.float32)


def camera_view(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(look-at point, camera position) that frame the whole trajectory: looking at its
    bounding box's centre from the south-west, 40 degrees above the horizon, far enough that
    the box fits the view."""
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 4.0)  # rooms too
    distance = 0.85 * radius / np.tan(np.radians(50.0) / 2)  # the client's default fov
    elev, azim = np.radians(40.0), np.radians(-120.0)
    direction = np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])
    return centre, centre + distance * direction
