"""Database operations shared by the routes, the workers, the CLI (admin, demo) and the tests,
one module per group of models; callers use them as ``crud.NAME`` (this package's names).

Every query of the service lives here (migrations aside), so the rules of who may see what
(``access``) and how a run is leased (``leases``) are in one place.
"""

from paloc_server.crud.access import get_owned, get_visible, share
from paloc_server.crud.errors import ConflictError, ForbiddenError, NotFoundError
from paloc_server.crud.evaluations import (
    evaluations_of_run,
    get_visible_evaluation,
    scored_on_sequence,
)
from paloc_server.crud.leases import (
    cancel_requested,
    claim_run,
    end_attempt,
    finish_run,
    forgotten_queued,
    heartbeat,
    lease_held,
    leases_of_worker,
    refresh_queued_at,
    release_lease,
    stale_leases,
    store_attempt_log,
)
from paloc_server.crud.resources import add_resource, find_duplicate, resources_of, used_by_runs
from paloc_server.crud.runs import (
    artifact_of,
    artifacts_of,
    attempt_of,
    attempts_of,
    cancel_run,
    create_run,
    run_fingerprints,
    runs_by_ids,
    runs_of,
)
from paloc_server.crud.submissions import (
    get_submission,
    score_of,
    scores_of,
    submission_of_suite,
    submissions_of,
)
from paloc_server.crud.suites import (
    add_version,
    all_suites,
    check_maintainer,
    get_suite,
    sequences_of,
    suite_by_name,
    versions_of,
)
from paloc_server.crud.uploads import unfinished_uploads, uploads_of
from paloc_server.crud.users import (
    all_users,
    create_user,
    issue_token,
    revoke_tokens,
    rotate_sign_in_tokens,
    tokens_of,
    user_by_name,
)
from paloc_server.crud.workers import (
    beat_worker,
    forget_worker,
    forget_workers,
    live_workers,
    queued_runs,
    worker_seen_at,
)

__all__ = [
    "ConflictError",
    "ForbiddenError",
    "NotFoundError",
    "add_resource",
    "add_version",
    "all_suites",
    "all_users",
    "artifact_of",
    "artifacts_of",
    "attempt_of",
    "attempts_of",
    "beat_worker",
    "cancel_requested",
    "cancel_run",
    "check_maintainer",
    "claim_run",
    "create_run",
    "create_user",
    "end_attempt",
    "evaluations_of_run",
    "find_duplicate",
    "finish_run",
    "forget_worker",
    "forget_workers",
    "forgotten_queued",
    "get_owned",
    "get_submission",
    "get_suite",
    "get_visible",
    "get_visible_evaluation",
    "heartbeat",
    "issue_token",
    "lease_held",
    "leases_of_worker",
    "live_workers",
    "queued_runs",
    "refresh_queued_at",
    "release_lease",
    "resources_of",
    "revoke_tokens",
    "rotate_sign_in_tokens",
    "run_fingerprints",
    "runs_by_ids",
    "runs_of",
    "score_of",
    "scored_on_sequence",
    "scores_of",
    "sequences_of",
    "share",
    "stale_leases",
    "store_attempt_log",
    "submission_of_suite",
    "submissions_of",
    "suite_by_name",
    "tokens_of",
    "unfinished_uploads",
    "uploads_of",
    "used_by_runs",
    "user_by_name",
    "versions_of",
    "worker_seen_at",
]
