"""The benchmark quota holds under concurrency: N submissions at once (2, 4, 8, 16 threads
released together) against a quota of 2 get at most 2 accepted, on SQLite and PostgreSQL,
both through the database layer (a session per thread) and against a real API process; a
slot older than the window is taken again; and a refused submission uses its slot."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from datetime import timedelta
from pathlib import Path

import httpx
import pytest
from sqlalchemy import func, select, update

from helpers.service import Service, drop_pg_schema, pg_schema_url, start_service, stop_service
from helpers.suites import estimate, ground_truth, publish_run, tum_text
from paloc_server import crud
from paloc_server.benchmark.quota import QuotaError, claim_quota, used_today
from paloc_server.core.config import Settings
from paloc_server.core.db import make_engine, make_sessionmaker, migrate
from paloc_server.core.storage import Storage
from paloc_server.models import QuotaClaim, Suite, User, utcnow

BACKENDS = ["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)]
COUNTS = [2, 4, 8, 16]
QUOTA = 2
ROWS = {"a": ground_truth(t0=100.0), "b": ground_truth(t0=500.0, bend=5.0)}


def _settings(backend: str, data_dir: Path) -> tuple[Settings, str | None]:
    if backend == "postgres":
        url, schema = pg_schema_url()
        return Settings(data_dir=data_dir, database_url=url), schema
    return Settings(data_dir=data_dir), None


@pytest.fixture(params=BACKENDS)
def sessions(request: pytest.FixtureRequest, tmp_path: Path):  # type: ignore[no-untyped-def]
    settings, schema = _settings(request.param, tmp_path / "data")
    engine = make_engine(settings)
    try:
        migrate(engine, settings)
        yield make_sessionmaker(engine)
    finally:
        engine.dispose()
        if schema:
            drop_pg_schema(schema)


def _suite_and_user(sessions, name: str) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    with sessions() as db:
        user = crud.create_user(db, username=f"u-{name}")
        suite = Suite(owner_id=user.id, name=name, quota_per_day=QUOTA)
        db.add(suite)
        db.commit()
        return suite.id, user.id


def _race(count: int, attempt) -> list:  # type: ignore[no-untyped-def]
    """``attempt()`` in ``count`` threads released at the same instant."""
    barrier = threading.Barrier(count)

    def one():  # type: ignore[no-untyped-def]
        barrier.wait()
        return attempt()

    with ThreadPoolExecutor(count) as pool:
        return list(pool.map(lambda _: one(), range(count)))


@pytest.mark.parametrize("count", COUNTS)
def test_concurrent_claims_never_exceed_the_quota(sessions, count: int) -> None:  # type: ignore[no-untyped-def]
    suite_id, user_id = _suite_and_user(sessions, f"s{count}")

    def attempt() -> bool:
        with sessions() as db:
            suite, user = db.get(Suite, suite_id), db.get(User, user_id)
            try:
                claim_quota(db, suite, user)
                return True
            except QuotaError:
                return False

    taken = _race(count, attempt)
    assert sum(taken) == QUOTA, taken
    with sessions() as db:
        rows = db.scalar(select(func.count()).select_from(QuotaClaim)) or 0
        assert rows == QUOTA
        assert used_today(db, db.get(Suite, suite_id), db.get(User, user_id)) == QUOTA


def test_a_slot_older_than_a_day_is_taken_again_once(sessions) -> None:  # type: ignore[no-untyped-def]
    suite_id, user_id = _suite_and_user(sessions, "window")
    with sessions() as db:
        suite, user = db.get(Suite, suite_id), db.get(User, user_id)
        for _ in range(QUOTA):
            claim_quota(db, suite, user)
        with pytest.raises(QuotaError) as caught:
            claim_quota(db, suite, user)
        assert 0 < caught.value.retry_after <= 86_400
        db.execute(
            update(QuotaClaim)
            .where(QuotaClaim.slot == 0)
            .values(claimed_at=utcnow() - timedelta(days=1, seconds=5))
        )
        db.commit()

    def attempt() -> bool:
        with sessions() as db:
            try:
                claim_quota(db, db.get(Suite, suite_id), db.get(User, user_id))
                return True
            except QuotaError:
                return False

    assert sum(_race(8, attempt)) == 1  # the expired slot, to exactly one of eight


# -- against a real API process ------------------------------------------------------------


@pytest.fixture(scope="module", params=BACKENDS)
def served(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    root = tmp_path_factory.mktemp(f"quota-{request.param}")
    service, admin = start_service(root / "svc", request.param)
    try:
        member = service.create_user("member")
        settings = Settings(
            data_dir=Path(service.env["PALOC_DATA_DIR"]),
            database_url=service.env.get("PALOC_DATABASE_URL"),
        )
        engine = make_engine(settings)
        try:
            sessions, storage = make_sessionmaker(engine), Storage(settings.storage_path)
            runs = {name: publish_run(sessions, storage, "admin", r) for name, r in ROWS.items()}
        finally:
            engine.dispose()
        yield service, admin, member, runs
    finally:
        stop_service(service)


def _make_suite(service: Service, admin: str, name: str, runs: dict[str, int]) -> int:
    created = httpx.post(
        f"{service.url}/api/v1/suites",
        headers={"Authorization": f"Bearer {admin}"},
        json={
            "name": name,
            "quota_per_day": QUOTA,
            "sequences": [
                {"name": "a", "run_id": runs["a"]},
                {"name": "b", "run_id": runs["b"], "hidden": True},
            ],
        },
    )
    assert created.status_code == 201, created.text
    return created.json()["id"]


def _files(seed: int) -> list[tuple[str, tuple[str, bytes]]]:
    return [
        ("files", (f"{name}.tum", tum_text(estimate(rows, 0.01, seed=seed + i)).encode()))
        for i, (name, rows) in enumerate(ROWS.items())
    ]


@pytest.mark.parametrize("count", COUNTS)
def test_concurrent_submissions_to_a_real_server_never_exceed_the_quota(
    served: tuple[Service, str, str, dict[str, int]], count: int
) -> None:
    service, admin, member, runs = served
    suite = _make_suite(service, admin, f"race{count}", runs)
    bodies = [_files(seed) for seed in range(count)]
    lock, turn = threading.Lock(), iter(range(count))

    def attempt() -> int:
        with lock:
            body = bodies[next(turn)]
        response = httpx.post(
            f"{service.url}/api/v1/suites/{suite}/submissions",
            headers={"Authorization": f"Bearer {member}"},
            files=body,
            data={"label": "race"},
            timeout=120,
        )
        assert response.status_code in (201, 429), response.text
        return response.status_code

    codes = _race(count, attempt)
    assert codes.count(201) == QUOTA, codes
    listed = httpx.get(
        f"{service.url}/api/v1/suites/{suite}/submissions?mine=true",
        headers={"Authorization": f"Bearer {member}"},
    ).json()
    assert len(listed) == QUOTA
