"""The files a simulated sequence writes into its output directory, named once.

Named before anything is simulated so that an existing sequence is refused up front (unless
``overwrite``) rather than half replaced after minutes of ray casting.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from paloc.errors import ConfigError

if TYPE_CHECKING:
    from paloc.sim.sim_config import SimConfig

BAG_NAMES = {"ros1": "sequence.bag", "mcap": "sequence_mcap", "sqlite": "sequence_sqlite"}


def output_files(config: SimConfig, out: Path) -> dict[str, Path]:
    """Key -> path of every file the sequence writes (``bag_<fmt>``, GT, metadata, map)."""
    files: dict[str, Path] = {}
    if config.write_bags:
        for fmt in config.formats:
            files[f"bag_{fmt}"] = out / BAG_NAMES[fmt]
    files.update(
        {
            "gt_imu": out / "gt_imu.tum",
            "gt_scans": out / "gt_scans.tum",
            "imu_bias": out / "imu_bias.txt",
            "metadata": out / "metadata.json",
        }
    )
    if config.write_map:
        files["map_pcd"] = out / "map.pcd"
        files["map_ply"] = out / "map.ply"
    if not config.overwrite:
        existing = [p.name for p in files.values() if p.exists()]
        if existing:
            raise ConfigError("out", f"{out} already holds {existing}; use overwrite")
    return files
