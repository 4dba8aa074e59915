"""Rows the job tests need in a migrated service database."""

from __future__ import annotations

from paloc_server import crud
from paloc_server.models import PriorMap, Sequence, utcnow


def new_run(sessions, max_attempts: int = 3) -> int:  # type: ignore[no-untyped-def]
    with sessions() as db:
        user = crud.create_user(db, username=f"u{utcnow().timestamp()}")
        seq = Sequence(
            owner_id=user.id,
            name="s",
            filename="s.bag",
            sha256="a" * 64,
            size=1,
            storage_key="k",
            info={},
        )
        pmap = PriorMap(
            owner_id=user.id,
            name="m",
            filename="m.pcd",
            sha256="b" * 64,
            size=1,
            storage_key="k",
            info={},
        )
        db.add_all([seq, pmap])
        db.flush()
        run = crud.create_run(
            db,
            owner=user,
            sequence=seq,
            prior_map=pmap,
            preset="",
            overrides={},
            initial_pose=None,
            max_attempts=max_attempts,
        )
        db.commit()
        return run.id
