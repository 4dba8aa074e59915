"""``paloc serve`` is the whole service in one command: API and an embedded worker on
SQLite and local storage. Checked with the paced stand-in engine; stopping serve stops its
worker too."""

from __future__ import annotations

import os
from pathlib import Path

import httpx

from helpers.service import (
    PALOC,
    Proc,
    Service,
    free_port,
    service_env,
    wait_for,
    write_small_bag,
    write_small_map,
)
from paloc_server.client import Client


def test_serve_runs_api_and_embedded_worker(tmp_path: Path) -> None:
    env = service_env(
        tmp_path / "data",
        PALOC_ENGINE="helpers.service:paced_engine",
        PALOC_TEST_JOURNAL=str(tmp_path / "journal"),
        PALOC_TEST_FRAMES="5",
    )
    port = free_port()
    serve = Proc(
        [*PALOC, "serve", "--port", str(port), "--data-dir", str(tmp_path / "data")],
        env,
        tmp_path / "serve.log",
    )
    try:
        url = f"http://127.0.0.1:{port}"

        def healthy() -> bool:
            try:
                return httpx.get(f"{url}/healthz", timeout=1).status_code == 200
            except httpx.TransportError:
                return False

        wait_for(healthy, 60, what=f"paloc serve to answer:\n{serve.tail()}")
        admin = Service(tmp_path, env)
        client = Client(url, admin.create_user("root", "admin"))
        seq = client.upload(write_small_bag(tmp_path / "s.bag"), "sequence")["resource_id"]
        pmap = client.upload(write_small_map(tmp_path / "m.pcd"), "map")["resource_id"]
        run = client.wait(client.create_run(seq, pmap)["id"], poll_s=0.3, timeout_s=90)
        assert run["state"] == "succeeded", serve.tail()
        worker_pid = int(run["worker"].rsplit(":", 1)[1])
        assert worker_pid != serve.pid  # computed by the embedded worker process
    finally:
        serve.stop()
    assert serve.popen.returncode is not None
    wait_for(
        lambda: not os.path.exists(f"/proc/{worker_pid}"),
        15,
        what="the embedded worker to exit with serve",
    )


def test_web_ui_is_served_next_to_the_api(tmp_path: Path) -> None:
    from helpers.service import start_service, stop_service

    web = tmp_path / "web"
    web.mkdir()
    (web / "index.html").write_text("<html><body>sign in</body></html>")
    service, token = start_service(tmp_path / "svc", "sqlite", PALOC_WEB_DIR=str(web))
    try:
        page = httpx.get(f"{service.url}/")
        assert page.status_code == 200 and "sign in" in page.text  # public: the sign-in page
        missing = httpx.get(
            f"{service.url}/api/v1/nothing/here", headers={"Authorization": f"Bearer {token}"}
        )
        assert missing.status_code == 404 and missing.json()["detail"]
        assert httpx.get(f"{service.url}/openapi.json").json()["info"]["title"] == "PALoc-GT"
    finally:
        stop_service(service)


def test_a_database_it_cannot_reach_is_one_line_naming_the_setting(tmp_path: Path) -> None:
    import subprocess

    for url, says in (
        ("postgresql+psycopg://lab:secret@127.0.0.1:1/gt", "cannot use the database"),
        ("nosuch://somewhere", "not a database URL we can use"),
    ):
        env = service_env(tmp_path / "data", database_url=url)
        for command in (["serve", "--port", str(free_port())], ["worker"]):
            done = subprocess.run(
                [*PALOC, *command], env=env, capture_output=True, text=True, timeout=120
            )
            lines = done.stderr.strip().splitlines()
            assert done.returncode == 2 and len(lines) == 1, done.stderr
            assert lines[0].startswith("error: PALOC_DATABASE_URL: ") and says in lines[0]
            assert "secret" not in done.stderr  # the password is not printed
