"""Benchmarks over the API (in-process, SQLite): suites of sequences with public and hidden
ground truth, submissions validated and scored at once, quotas, re-designation to a new
version that rescores everything and keeps the old one, the coverage rule, leaderboards and
comparisons; and that no route gives a member the hidden ground truth."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from helpers.service import drop_pg_schema, pg_schema_url
from helpers.suites import add_user, estimate, ground_truth, publish_run, tum_text, zipped
from paloc_server.api.routes.events import changed_runs
from paloc_server.app import create_app
from paloc_server.core.config import Settings

A_ROWS, B_ROWS = ground_truth(t0=100.0), ground_truth(t0=500.0, bend=5.0)


@dataclass
class Bench:
    client: TestClient
    tokens: dict[str, str]
    runs: dict[str, int]
    publish: object

    def call(self, who: str, method: str, path: str, **kwargs):  # type: ignore[no-untyped-def]
        headers = {"Authorization": f"Bearer {self.tokens[who]}", **kwargs.pop("headers", {})}
        return self.client.request(method, f"/api/v1{path}", headers=headers, **kwargs)

    def make_suite(self, name: str = "hall", **fields) -> dict:  # type: ignore[no-untyped-def]
        body = {
            "name": name,
            "sequences": [
                {"name": "a", "run_id": self.runs["a"]},
                {"name": "b", "run_id": self.runs["b"], "hidden": True},
            ],
            **fields,
        }
        response = self.call("maintainer", "POST", "/suites", json=body)
        assert response.status_code == 201, response.text
        return response.json()

    def submit(self, who: str, suite: int, files: dict[str, str], label: str = "slam"):  # type: ignore[no-untyped-def]
        form = [("files", (name, text.encode())) for name, text in files.items()]
        return self.call(who, "POST", f"/suites/{suite}/submissions", files=form,
                         data={"label": label})  # fmt: skip


def both(sigma: float, keep: float = 1.0, seed: int = 0) -> dict[str, str]:
    return {
        "a.tum": tum_text(estimate(A_ROWS, sigma, keep, seed)),
        "b.tum": tum_text(estimate(B_ROWS, sigma, keep, seed + 1)),
    }


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def bench(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Bench]:
    """The API on SQLite or PostgreSQL with a maintainer, a member and an admin, and two
    ground-truth runs of the maintainer."""
    schema = None
    if request.param == "postgres":
        url, schema = pg_schema_url()
        settings = Settings(data_dir=tmp_path / "data", database_url=url)
    else:
        settings = Settings(data_dir=tmp_path / "data")
    app = create_app(settings)
    try:
        yield from _bench(app)
    finally:
        app.state.engine.dispose()
        if schema:
            drop_pg_schema(schema)


def _bench(app) -> Iterator[Bench]:  # type: ignore[no-untyped-def]
    with TestClient(app) as client:
        sessions, storage = app.state.sessionmaker, app.state.storage
        tokens = {name: add_user(sessions, name) for name in ("maintainer", "member")}
        tokens["admin"] = add_user(sessions, "boss", "admin")

        def publish(rows: np.ndarray) -> int:
            return publish_run(sessions, storage, "maintainer", rows)

        runs = {"a": publish(A_ROWS), "b": publish(B_ROWS)}
        yield Bench(client, tokens, runs, publish)


def test_a_submission_is_scored_per_sequence_and_overall(bench: Bench) -> None:
    suite = bench.make_suite(formula={"scale_m": 0.05, "min_coverage": 0.99})
    assert suite["version"] == 1 and "100 * exp(-ATE / 0.05 m)" in suite["formula_text"]
    assert [s["run_id"] for s in suite["sequences"]] == [bench.runs["a"], bench.runs["b"]]
    response = bench.submit("member", suite["id"], both(0.02))
    assert response.status_code == 201, response.text
    result = response.json()
    a, b = result["sequences"]
    assert a["sequence"] == "a" and b["sequence"] == "b" and b["hidden"]
    for entry in (a, b):
        assert 0.02 < entry["ate_rmse"] < 0.05  # sqrt(3) * 2 cm, less what SE(3) absorbs
        assert entry["coverage"] == 1.0 and entry["ground_truth_poses"] == 300
        assert entry["drift_pct"] is not None and entry["rpe_rmse"] > 0
        assert entry["score"] == pytest.approx(100 * math.exp(-entry["ate_rmse"] / 0.05))
    assert result["score"] == pytest.approx((a["score"] + b["score"]) / 2)
    assert result["ate_rmse"] == pytest.approx((a["ate_rmse"] + b["ate_rmse"]) / 2)
    assert result["evaluator_version"] and result["version"] == 1
    # a zip of the same files is the same submission
    archive = zipped({f"results/{k}": v for k, v in both(0.02).items()})
    again = bench.call("member", "POST", f"/suites/{suite['id']}/submissions",
                       files=[("files", ("run.zip", archive))], data={"label": "slam"})  # fmt: skip
    assert again.status_code == 201, again.text
    assert again.json()["score"] == pytest.approx(result["score"])


def test_bad_submissions_are_one_clear_error(bench: Bench) -> None:
    suite = bench.make_suite()["id"]
    missing = bench.submit("member", suite, {"a.tum": both(0.01)["a.tum"], "c.tum": "1 0 0"})
    assert missing.status_code == 422
    detail = missing.json()["detail"]
    assert "missing sequences: b" in detail and "not sequences of this suite: c" in detail
    assert "\n" not in detail and "Traceback" not in detail
    broken = bench.submit("member", suite, {**both(0.01), "b.tum": "not a trajectory\n"})
    assert broken.status_code == 422 and broken.json()["detail"].startswith("b.tum: ")
    elsewhere = estimate(A_ROWS, 0.01)
    elsewhere[:, 0] += 1000  # covers no time of the ground truth
    late = bench.submit("member", suite, {**both(0.01), "a.tum": tum_text(elsewhere)})
    assert late.status_code == 422 and "a.tum" in late.json()["detail"]
    not_zip = bench.call("member", "POST", f"/suites/{suite}/submissions",
                         files=[("files", ("x.zip", b"PK no zip"))])  # fmt: skip
    assert not_zip.status_code == 422 and "x.zip: not a readable zip" in not_zip.json()["detail"]
    listed = bench.call("member", "GET", f"/suites/{suite}/submissions").json()
    assert listed == []  # nothing refused was stored (but each used a quota slot)


def test_a_tus_upload_per_sequence_is_one_submission(bench: Bench) -> None:
    import base64

    suite = bench.make_suite()["id"]
    ids = []
    for name, text in both(0.01).items():
        meta = ",".join(
            f"{k} {base64.b64encode(v.encode()).decode()}"
            for k, v in (("kind", "trajectory"), ("filename", name))
        )
        created = bench.call("member", "POST", "/uploads", headers={
            "Tus-Resumable": "1.0.0", "Upload-Length": str(len(text)),
            "Upload-Metadata": meta})  # fmt: skip
        assert created.status_code == 201, created.text
        location = created.headers["Location"]
        patched = bench.client.patch(location, content=text.encode(), headers={
            "Authorization": f"Bearer {bench.tokens['member']}", "Tus-Resumable": "1.0.0",
            "Upload-Offset": "0", "Content-Type": "application/offset+octet-stream"})  # fmt: skip
        assert patched.status_code == 204
        ids.append(location.rsplit("/", 1)[1])
    response = bench.call("member", "POST", f"/suites/{suite}/submissions/uploads",
                          json={"label": "tus", "uploads": ids})  # fmt: skip
    assert response.status_code == 201, response.text
    assert [s["sequence"] for s in response.json()["sequences"]] == ["a", "b"]
    foreign = bench.call("maintainer", "POST", f"/suites/{suite}/submissions/uploads",
                         json={"uploads": ids})  # fmt: skip
    assert foreign.status_code == 404  # another user's uploads


def test_quota_refuses_the_next_submission_with_retry_after(bench: Bench) -> None:
    suite = bench.make_suite(quota_per_day=2)["id"]
    for seed in (1, 2):
        assert bench.submit("member", suite, both(0.01, seed=seed)).status_code == 201
    refused = bench.submit("member", suite, both(0.01, seed=3))
    assert refused.status_code == 429
    assert "quota: 2 submissions per day" in refused.json()["detail"]
    assert 0 < int(refused.headers["Retry-After"]) <= 86400
    assert bench.call("member", "GET", f"/suites/{suite}").json()["submissions_today"] == 2
    # per user and per suite: the maintainer, another suite and the admin are not refused
    assert bench.submit("maintainer", suite, both(0.01)).status_code == 201
    other = bench.make_suite("other", quota_per_day=2)["id"]
    assert bench.submit("member", other, both(0.01)).status_code == 201
    for _ in range(3):
        assert bench.submit("admin", suite, both(0.01)).status_code == 201


def test_a_refused_submission_counts_against_the_quota(bench: Bench) -> None:
    suite = bench.make_suite(quota_per_day=2)["id"]
    broken = bench.submit("member", suite, {**both(0.01), "b.tum": "not a trajectory\n"})
    assert broken.status_code == 422
    assert bench.call("member", "GET", f"/suites/{suite}").json()["submissions_today"] == 1
    assert bench.submit("member", suite, both(0.01)).status_code == 201
    refused = bench.submit("member", suite, both(0.01, seed=4))
    assert refused.status_code == 429 and "refused ones count too" in refused.json()["detail"]
    assert len(bench.call("member", "GET", f"/suites/{suite}/submissions?mine=true").json()) == 1


def test_a_refusal_does_not_reveal_the_hidden_ground_truth(bench: Bench) -> None:
    suite = bench.make_suite(quota_per_day=None)["id"]
    for shift, keep in ((1000.0, 1.0), (0.0, 0.005)):  # no time in common; two poses
        rows = estimate(B_ROWS, 0.01, keep=keep)
        rows[:, 0] += shift
        refused = bench.submit("member", suite, {**both(0.01), "b.tum": tum_text(rows)})
        assert refused.status_code == 422, refused.text
        detail = refused.json()["detail"]
        assert detail.startswith("b.tum: ") and "hidden ground truth" in detail, detail
        span = f"{B_ROWS[0, 0]:.1f}"[:3]  # 500.0: the hidden reference's first stamp
        assert span not in detail and "spans" not in detail and "300" not in detail, detail
    # a public sequence's refusal still says why in full
    rows = estimate(A_ROWS, 0.01)
    rows[:, 0] += 1000.0
    public = bench.submit("member", suite, {**both(0.01), "a.tum": tum_text(rows)})
    assert public.status_code == 422 and "spans" in public.json()["detail"]


def test_the_coverage_rule_scores_a_partial_trajectory_zero(bench: Bench) -> None:
    strict = bench.make_suite("strict", formula={"min_coverage": 0.99})["id"]
    lenient = bench.make_suite("lenient", formula={"min_coverage": 0.9})["id"]
    partial = both(0.01, keep=0.95)
    scored = bench.submit("member", strict, partial).json()
    for entry in scored["sequences"]:
        assert entry["coverage"] == pytest.approx(0.95, abs=0.004)
        assert entry["ate_rmse"] < 0.03 and entry["score"] == 0.0
    assert scored["score"] == 0.0 and scored["coverage"] == pytest.approx(0.95, abs=0.004)
    assert bench.submit("member", lenient, partial).json()["score"] > 70
    assert bench.submit("member", strict, both(0.01)).json()["score"] > 70


def test_redesignation_makes_a_version_rescores_and_keeps_the_old(bench: Bench) -> None:
    suite = bench.make_suite()["id"]
    first = bench.submit("member", suite, both(0.01)).json()
    moved = A_ROWS.copy()
    moved[:, 2] += 0.3 * np.sin(np.arange(len(moved)) / 10)  # corrected by up to 30 cm
    new_run = bench.publish(moved)
    refused = bench.call("member", "PUT", f"/suites/{suite}/sequences/a", json={"run_id": new_run})
    assert refused.status_code == 403  # only the maintainer (or an admin) designates
    response = bench.call("maintainer", "PUT", f"/suites/{suite}/sequences/a",
                          json={"run_id": new_run})  # fmt: skip
    assert response.status_code == 200, response.text
    detail = response.json()
    assert detail["version"] == 2 and [v["version"] for v in detail["versions"]] == [1, 2]
    assert detail["sequences"][0]["run_id"] == new_run
    assert [s["hidden"] for s in detail["sequences"]] == [False, True]  # as they were
    old = bench.call("member", "GET", f"/suites/{suite}?version=1").json()
    assert old["sequences"][0]["run_id"] == bench.runs["a"] and old["shown_version"] == 1
    v1 = bench.call("member", "GET", f"/submissions/{first['id']}?version=1").json()
    v2 = bench.call("member", "GET", f"/submissions/{first['id']}").json()
    assert v1["score"] == pytest.approx(first["score"]) and v2["version"] == 2
    assert v2["sequences"][0]["ate_rmse"] > 0.15 > v1["sequences"][0]["ate_rmse"]
    assert v2["sequences"][1]["ate_rmse"] == pytest.approx(v1["sequences"][1]["ate_rmse"])
    boards = [bench.call("member", "GET", f"/suites/{suite}/leaderboard?version={v}").json()
              for v in (1, 2)]  # fmt: skip
    assert boards[0][0]["score"] == pytest.approx(first["score"])
    assert boards[1][0]["score"] < first["score"]
    # a submission after the change is scored against version 2 only
    later = bench.submit("member", suite, {**both(0.01), "a.tum": tum_text(moved)}).json()
    assert later["version"] == 2 and later["sequences"][0]["ate_rmse"] < 1e-6
    assert (
        bench.call("member", "GET", f"/submissions/{later['id']}?version=1").json()["score"] is None
    )


def test_a_ground_truth_the_stored_files_miss_scores_them_zero_with_the_reason(
    bench: Bench,
) -> None:
    suite = bench.make_suite()["id"]
    first = bench.submit("member", suite, both(0.01)).json()
    later = bench.publish(ground_truth(t0=900.0))  # another recording: no time in common
    moved = bench.call("maintainer", "PUT", f"/suites/{suite}/sequences/b",
                       json={"run_id": later})  # fmt: skip
    assert moved.status_code == 200, moved.text
    rescored = bench.call("member", "GET", f"/submissions/{first['id']}").json()
    a, b = rescored["sequences"]
    assert a["score"] > 0 and b["score"] == 0.0 and b["ate_rmse"] is None
    assert b["error"].startswith("b.tum: ") and "report" not in b  # still hidden
    assert rescored["score"] == pytest.approx(a["score"] / 2)


def test_leaderboard_best_latest_median_sort_filter_and_csv(bench: Bench) -> None:
    suite = bench.make_suite(quota_per_day=None)["id"]
    sigmas = {"lio": [0.03, 0.005, 0.02], "vio": [0.01, 0.09], "old-vio": [0.08]}
    ids = {}
    for label, values in sigmas.items():
        for seed, sigma in enumerate(values):
            ids[label, sigma] = bench.submit("member", suite, both(sigma, seed=seed), label).json()
    url = f"/suites/{suite}/leaderboard"

    def board(query: str = "") -> list[dict]:
        response = bench.call("member", "GET", f"{url}?{query}")
        assert response.status_code == 200, response.text
        return response.json()

    best = board()
    assert [r["label"] for r in best] == ["lio", "vio", "old-vio"]
    assert [r["rank"] for r in best] == [1, 2, 3]
    assert best[0]["submission_id"] == ids["lio", 0.005]["id"] and best[0]["submissions"] == 3
    latest = board("aggregate=latest")
    assert [r["label"] for r in latest] == ["lio", "old-vio", "vio"]  # 2, 8, 9 cm
    assert latest[0]["submission_id"] == ids["lio", 0.02]["id"]
    median = board("aggregate=median&n=3")
    lio = next(r for r in median if r["label"] == "lio")
    middle = sorted(ids["lio", s]["ate_rmse"] for s in sigmas["lio"])[1]
    assert lio["ate_rmse"] == pytest.approx(middle) and lio["submissions"] == 3
    by_ate = board("sort=ate_rmse")
    assert [r["ate_rmse"] for r in by_ate] == sorted(r["ate_rmse"] for r in by_ate)
    assert [r["label"] for r in board("sort=ate_rmse&reverse=true")] == ["old-vio", "vio", "lio"]
    assert [r["label"] for r in board("label=VIO")] == ["vio", "old-vio"]
    one = board("sequence=b")
    assert one[0]["ate_rmse"] == pytest.approx(ids["lio", 0.005]["sequences"][1]["ate_rmse"])
    exported = bench.call("member", "GET", f"{url}?format=csv&sort=ate_rmse")
    assert exported.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(exported.text)))
    assert [r["label"] for r in rows] == [r["label"] for r in by_ate]
    assert float(rows[0]["ate_rmse"]) == pytest.approx(by_ate[0]["ate_rmse"])
    assert bench.call("member", "GET", f"{url}?sequence=zz").status_code == 404
    assert bench.call("member", "GET", f"{url}?sort=name").status_code == 422


def test_two_submissions_compare_sequence_by_sequence(bench: Bench) -> None:
    suite = bench.make_suite()["id"]
    good = bench.submit("member", suite, both(0.01), "good").json()
    bad = bench.submit("member", suite, both(0.05), "bad").json()
    response = bench.call("member", "GET", f"/suites/{suite}/compare?a={good['id']}&b={bad['id']}")
    assert response.status_code == 200, response.text
    comparison = response.json()
    assert [r["sequence"] for r in comparison["sequences"]] == ["a", "b"]
    pairs = zip(good["sequences"], bad["sequences"], strict=True)
    for row, (before, after) in zip(comparison["sequences"], pairs, strict=True):
        change = after["ate_rmse"] - before["ate_rmse"]
        assert row["difference"]["ate_rmse"] == pytest.approx(change)
        assert row["difference"]["score"] < 0
    other = bench.make_suite("other")["id"]
    stray = bench.call("member", "GET", f"/suites/{other}/compare?a={good['id']}&b={bad['id']}")
    assert stray.status_code == 404


def test_leaderboard_csv_neutralises_formula_cells(bench: Bench) -> None:
    suite = bench.make_suite(quota_per_day=None)["id"]
    labels = ['=HYPERLINK("http://evil.example","click")', "+cmd|' /C calc'!A0", "-2+3",
              "@SUM(A1:A9)", "plain"]  # fmt: skip
    for seed, label in enumerate(labels):
        response = bench.submit("member", suite, both(0.01 + 0.01 * seed, seed=seed), label)
        assert response.status_code == 201, response.text
    exported = bench.call("member", "GET", f"/suites/{suite}/leaderboard?format=csv")
    rows = {r["label"].lstrip("'"): r for r in csv.DictReader(io.StringIO(exported.text))}
    assert set(rows) == set(labels)
    for label in labels[:-1]:
        assert rows[label]["label"] == "'" + label, rows[label]
    assert rows["plain"]["label"] == "plain"
    assert float(rows["plain"]["ate_rmse"]) > 0  # numbers stay numbers


def test_csv_cells_starting_like_a_formula_are_prefixed() -> None:
    from datetime import datetime

    from paloc_server.benchmark.leaderboard import to_csv

    row = {"rank": 1, "label": "\t=1+1", "username": "@bob", "submissions": 1,
           "submission_id": 1, "score": -3.5, "created_at": datetime(2026, 1, 1)}  # fmt: skip
    for start in ("=", "+", "-", "@", "\t", "\r"):
        text = to_csv([{**row, "label": f"{start}x"}])
        parsed = next(csv.DictReader(io.StringIO(text)))
        assert parsed["label"] == f"'{start}x" and parsed["username"] == "'@bob"
        assert parsed["score"] == "-3.5"


def test_creating_a_suite_checks_names_runs_and_options(bench: Bench) -> None:
    def create(who: str = "maintainer", **body) -> tuple[int, str]:  # type: ignore[no-untyped-def]
        body = {"name": "x", "sequences": [{"name": "a", "run_id": bench.runs["a"]}], **body}
        response = bench.call(who, "POST", "/suites", json=body)
        return response.status_code, response.json().get("detail", "")

    assert create("member")[0] == 404  # someone else's run is not theirs to designate
    assert create(formula={"scale_m": -1})[1].startswith("formula.scale_m: ")
    assert create(params={"align": "affine"})[1].startswith("params.align: ")
    assert create(sequences=[{"name": "a b", "run_id": 1}])[0] == 422
    twice = [{"name": "a", "run_id": bench.runs["a"]}, {"name": "a", "run_id": bench.runs["b"]}]
    assert "a named more than once" in create(sequences=twice)[1]
    assert create()[0] == 201
    assert create()[0] == 409


def test_a_scene_link_from_before_the_hiding_stops_working(bench: Bench) -> None:
    """Checked when the link is served: a member's link issued the instant before the run is
    hidden (it used to pass within ~1.6 s, links being stamped to the second) stops working;
    its owner's and an admin's, issued before or after, keep working."""
    hidden = bench.runs["b"]
    bench.call("maintainer", "POST", f"/runs/{hidden}/shares", json={"username": "member"})
    link = bench.call("member", "GET", f"/runs/{hidden}/viewer").json()["scene_url"]
    owners = bench.call("maintainer", "GET", f"/runs/{hidden}/viewer").json()["scene_url"]
    assert bench.client.get(link).text == "scene bytes"
    bench.make_suite()  # at once: no second passes between the link and the hiding
    refused = bench.client.get(link)
    assert refused.status_code == 403, refused.text
    assert "hidden ground truth of benchmark 'hall'" in refused.json()["detail"]
    assert bench.client.get(owners).status_code == 200
    fresh = bench.call("maintainer", "GET", f"/runs/{hidden}/viewer").json()["scene_url"]
    assert bench.client.get(fresh).status_code == 200
    admins = bench.call("admin", "GET", f"/runs/{hidden}/viewer").json()["scene_url"]
    assert bench.client.get(admins).status_code == 200
    assert bench.call("member", "GET", f"/runs/{hidden}/viewer").status_code == 403


def test_a_live_link_from_before_the_hiding_stops_working(bench: Bench) -> None:
    from paloc_server.api.routes.viewer import signed_live_query, signing_key

    hidden = bench.runs["b"]
    key = signing_key(bench.client.app.state.storage)  # type: ignore[attr-defined]
    member_query, _ = signed_live_query(key, hidden)
    owner_query, _ = signed_live_query(key, hidden, truth=True)
    assert bench.client.get(f"/scenes/{hidden}/live.json?{member_query}").status_code == 200
    bench.make_suite()
    refused = bench.client.get(f"/scenes/{hidden}/live.json?{member_query}")
    assert refused.status_code == 403 and "hidden ground truth" in refused.json()["detail"]
    kept = bench.client.get(f"/scenes/{hidden}/live.json?{owner_query}")
    assert kept.status_code == 200, kept.text


def test_a_members_evaluation_from_before_the_hiding_is_not_scored_again(bench: Bench) -> None:
    """The report the member got before stays theirs; a new score against the hidden run is
    refused like any other."""
    hidden = bench.runs["b"]
    bench.call("maintainer", "POST", f"/runs/{hidden}/shares", json={"username": "member"})
    trajectory = ("e.tum", tum_text(estimate(B_ROWS, 0.01)).encode())
    earlier = bench.call("member", "POST", f"/runs/{hidden}/evaluations",
                         files={"trajectory": trajectory})  # fmt: skip
    assert earlier.status_code == 201, earlier.text
    bench.make_suite()
    again = bench.call("member", "POST", f"/evaluations/{earlier.json()['id']}/rescore")
    assert again.status_code == 403
    assert "hidden ground truth of benchmark 'hall'" in again.json()["detail"]
    by_owner = bench.call("admin", "POST", f"/evaluations/{earlier.json()['id']}/rescore")
    assert by_owner.status_code == 200, by_owner.text


HIDDEN_KINDS = ("trajectory_tum", "diagnostics", "report", "viewer_scene")


def test_a_member_gets_no_hidden_ground_truth_by_any_route(bench: Bench) -> None:
    suite = bench.make_suite()["id"]
    hidden, public = bench.runs["b"], bench.runs["a"]
    for run in (hidden, public):  # a member the runs are shared with reads them...
        share = bench.call("maintainer", "POST", f"/runs/{run}/shares", json={"username": "member"})
        assert share.status_code == 201
    # ...and an evaluation the maintainer made against the hidden run earlier
    trajectory = ("e.tum", tum_text(estimate(B_ROWS, 0.01)).encode())
    own = bench.call("maintainer", "POST", f"/runs/{hidden}/evaluations",
                     files={"trajectory": trajectory})  # fmt: skip
    assert own.status_code == 201, own.text
    evaluation = own.json()["id"]
    submission = bench.submit("member", suite, both(0.01)).json()

    refused = [
        *(("GET", f"/runs/{hidden}/artifacts/{kind}") for kind in HIDDEN_KINDS),
        ("GET", f"/runs/{hidden}/logs"),
        ("GET", f"/runs/{hidden}/viewer"),
        ("GET", f"/runs/{hidden}/trajectory?rate=50"),
        ("GET", f"/runs/{hidden}/certificate"),
        ("GET", f"/runs/compare?ids={public}&ids={hidden}"),
        ("GET", f"/runs/{hidden}/evaluations"),
        ("GET", f"/evaluations/{evaluation}"),
        ("GET", f"/evaluations/{evaluation}/trajectory"),
    ]
    for method, path in refused:
        response = bench.call("member", method, path)
        assert response.status_code == 403, (path, response.text)
        assert "hidden ground truth of benchmark 'hall'" in response.json()["detail"]
    scored = bench.call("member", "POST", f"/runs/{hidden}/evaluations",
                        files={"trajectory": ("e.tum", tum_text(B_ROWS).encode())})  # fmt: skip
    assert scored.status_code == 403  # scored only through the benchmark, within its quota

    run = bench.call("member", "GET", f"/runs/{hidden}").json()
    assert run["initial_pose"] is None and run["ground_truth_hidden"] == "hall"
    member_id = bench.call("member", "GET", "/users/me").json()["id"]
    pushed = changed_runs(bench.client.app.state.sessionmaker, member_id, hidden, {})
    assert json.loads(pushed[0])["initial_pose"] is None  # nor in the run event stream
    listed = {r["id"]: r for r in bench.call("member", "GET", "/runs").json()}
    assert listed[hidden]["initial_pose"] is None and listed[public]["initial_pose"] is not None
    suite_view = bench.call("member", "GET", f"/suites/{suite}").json()
    assert [s["run_id"] for s in suite_view["sequences"]] == [public, None]
    for detail in (
        submission,
        bench.call("member", "GET", f"/submissions/{submission['id']}").json(),
    ):
        a, b = detail["sequences"]
        assert "report" in a and a["report"]["trajectory"]["alignment"]["matrix"]
        assert "report" not in b and b["ate_rmse"] > 0  # the aggregate figures only
    compared = bench.call(
        "member", "GET", f"/suites/{suite}/compare?a={submission['id']}&b={submission['id']}"
    ).json()
    assert all("report" not in row["b"] for row in compared["sequences"])

    # the public sequence's run is open to the member, as before
    assert (
        bench.call("member", "GET", f"/runs/{public}/artifacts/trajectory_tum").status_code == 200
    )
    # the maintainer who computed it and the admin see everything
    for who in ("maintainer", "admin"):
        for method, path in refused:
            assert bench.call(who, method, path).status_code in (200, 404), (who, path)
        full = bench.call(who, "GET", f"/submissions/{submission['id']}").json()
        assert "report" in full["sequences"][1]
        assert bench.call(who, "GET", f"/suites/{suite}").json()["sequences"][1]["run_id"] == hidden
