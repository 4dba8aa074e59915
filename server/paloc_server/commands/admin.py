"""``paloc admin``: create users and API tokens directly in the service database."""

from __future__ import annotations

from typing import Annotated

import typer

app = typer.Typer(help="Administer the service database (users, tokens).", no_args_is_help=True)


def _session():  # type: ignore[no-untyped-def]
    from paloc_server.core.config import get_settings
    from paloc_server.core.db import make_engine, make_sessionmaker, migrate

    settings = get_settings()
    engine = make_engine(settings)
    migrate(engine, settings)
    return make_sessionmaker(engine)()


def token_lifetime():  # type: ignore[no-untyped-def]
    from datetime import timedelta

    from paloc_server.core.config import get_settings

    return timedelta(days=get_settings().api_token_days)


@app.command("create-user")
def create_user(
    username: Annotated[str, typer.Argument(help="login name")],
    role: Annotated[str, typer.Option("--role", help="admin or member")] = "member",
    password: Annotated[str | None, typer.Option("--password", help="for the sign-in page")] = None,
    token_name: Annotated[str, typer.Option("--token-name")] = "cli",
) -> None:
    """Create a user and print a first API token (shown once)."""
    from paloc.errors import ConfigError
    from paloc_server import crud
    from paloc_server.schemas import check_new_user

    if role not in ("admin", "member"):
        raise ConfigError("--role", f"must be admin or member, not {role!r}")
    # the rules of the API's user creation (POST /users), before the database is opened
    check_new_user(username, role, password, {"password": "--password", "role": "--role"})
    with _session() as db:
        if crud.user_by_name(db, username=username):
            raise ConfigError("username", f"user {username!r} already exists")
        user = crud.create_user(db, username=username, role=role, password=password)
        token, _ = crud.issue_token(db, user=user, name=token_name, lifetime=token_lifetime())
        db.commit()
    typer.echo(token)


@app.command("create-token")
def create_token(
    username: Annotated[str, typer.Argument(help="existing user")],
    name: Annotated[str, typer.Option("--name")] = "cli",
) -> None:
    """Print a new API token for an existing user."""
    from paloc.errors import ConfigError
    from paloc_server import crud

    with _session() as db:
        user = crud.user_by_name(db, username=username)
        if user is None:
            raise ConfigError("username", f"no user {username!r}")
        token, _ = crud.issue_token(db, user=user, name=name, lifetime=token_lifetime())
        db.commit()
    typer.echo(token)


@app.command("revoke-tokens")
def revoke_tokens(username: Annotated[str, typer.Argument(help="existing user")]) -> None:
    """Revoke every API token of a user (a lost laptop, a leaked CI secret)."""
    from paloc.errors import ConfigError
    from paloc_server import crud

    with _session() as db:
        user = crud.user_by_name(db, username=username)
        if user is None:
            raise ConfigError("username", f"no user {username!r}")
        count = crud.revoke_tokens(db, user_id=user.id)
        db.commit()
    typer.echo(f"revoked {count} tokens of {username}")


@app.command("prune-uploads")
def prune_uploads(
    days: Annotated[
        float, typer.Option("--older-than-days", help="age of unfinished uploads")
    ] = 7.0,
) -> None:
    """Delete unfinished uploads (rows and part files) older than --older-than-days."""
    from datetime import timedelta

    from paloc_server import crud
    from paloc_server.core.config import get_settings
    from paloc_server.core.storage import Storage

    storage = Storage(get_settings().storage_path)
    with _session() as db:
        old = crud.unfinished_uploads(db, older_than=timedelta(days=days))
        for upload in old:
            storage.upload_part(upload.id).unlink(missing_ok=True)
            db.delete(upload)
        db.commit()
    typer.echo(f"pruned {len(old)} unfinished uploads")
