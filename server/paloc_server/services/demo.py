"""Demo content for ``paloc serve --demo``: a simulated sequence and its map, uploaded and
queued for a user ``demo`` (password ``demo-password``), so the UI has something to show.
"""

from __future__ import annotations

from pathlib import Path

from sqlalchemy.orm import Session

from paloc_server import crud
from paloc_server.client import sidecar_overrides
from paloc_server.core.storage import Storage
from paloc_server.models import Sequence, User
from paloc_server.services.inspect_upload import inspect_file
from paloc_server.services.simulator_truth import register_truth

DEMO_USER, DEMO_PASSWORD = "demo", "demo-password"


def ensure_demo_data(directory: Path, seconds: float = 8.0) -> tuple[Path, Path]:
    """The demo bag and map in ``directory``, simulated first if they are not there."""
    if not (directory / "metadata.json").exists():
        from paloc.sim.simulate import SimConfig, simulate_sequence

        simulate_sequence(
            SimConfig(scene="mcr", platform="handheld", lidar="vlp16", seconds=seconds, seed=1),
            directory,
        )
    bags = sorted(p for p in directory.iterdir() if p.suffix in (".bag", ".mcap", ".db3"))
    if not bags or not (directory / "map.pcd").exists():
        raise FileNotFoundError(f"{directory}: no bag or map.pcd after simulation")
    return bags[0], directory / "map.pcd"


def _register(db: Session, storage: Storage, user: User, kind: str, path: Path):  # type: ignore[no-untyped-def]
    key, digest = storage.put_file(path, suffix=path.suffix)
    existing = crud.find_duplicate(db, kind=kind, owner_id=user.id, sha256=digest)
    if existing is not None:
        return existing
    info = inspect_file(kind, storage.path(key), path.name)
    return crud.add_resource(
        db,
        kind=kind,
        owner_id=user.id,
        name=f"demo {path.stem}",
        filename=path.name,
        sha256=digest,
        size=path.stat().st_size,
        storage_key=key,
        info=info,
    )


def prepare_demo(db: Session, storage: Storage, directory: Path, max_attempts: int) -> int | None:
    """Create the demo user, sequence, map and (once) a run; returns a new run id to queue."""
    bag, map_path = ensure_demo_data(directory)
    user = crud.user_by_name(db, username=DEMO_USER) or crud.create_user(
        db, username=DEMO_USER, role="member", password=DEMO_PASSWORD
    )
    sequence = _register(db, storage, user, "sequence", bag)
    register_truth(storage, sequence, bag.parent)  # the run page shows the ATE against it
    prior_map = _register(db, storage, user, "map", map_path)
    db.commit()
    if crud.used_by_runs(db, model=Sequence, ident=sequence.id):
        return None
    # no initial pose: the engine finds the first pose in the map by itself
    run = crud.create_run(
        db,
        owner=user,
        sequence=sequence,
        prior_map=prior_map,
        preset="vlp16",
        overrides=sidecar_overrides(bag),
        initial_pose=None,
        max_attempts=max_attempts,
    )
    db.commit()
    return run.id
