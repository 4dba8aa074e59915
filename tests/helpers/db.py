"""Rows the job tests need in a migrated service database."""

from __future__ import annotations

from paloc_server import crud
from paloc_server.models import PriorMap, Sequence, utcnow


def new_run(sessions, max_attempts: int = 3) -> int:  # type: ignore[no-untyped-def]
    with sessions() as db:
        user = crud.create_user(db, username=f"u{utcnow().timestamp()}")
        run = add_run(db, user, sha256=("a" * 64, "b" * 64), max_attempts=max_attempts)
        db.commit()
        return run.id


def add_run(  # type: ignore[no-untyped-def]
    db,
    user,
    *,
    sha256: tuple[str, str],
    names: tuple[str, str] = ("s", "m"),
    initial_pose: list[float] | None = None,
    max_attempts: int = 3,
):
    """A queued run of ``user`` on a new sequence and prior map (rows only, no files)."""
    (seq_name, map_name), (seq_sha, map_sha) = names, sha256
    seq = Sequence(owner_id=user.id, name=seq_name, filename=f"{seq_name}.bag", sha256=seq_sha,
                   size=1, storage_key="k", info={})  # fmt: skip
    pmap = PriorMap(owner_id=user.id, name=map_name, filename=f"{map_name}.pcd", sha256=map_sha,
                    size=1, storage_key="k", info={})  # fmt: skip
    db.add_all([seq, pmap])
    db.flush()
    return crud.create_run(
        db,
        owner=user,
        sequence=seq,
        prior_map=pmap,
        preset="",
        overrides={},
        initial_pose=initial_pose,
        max_attempts=max_attempts,
    )
