"""``paloc admin``: create users and API tokens directly in the service database."""

from __future__ import annotations

from typing import Annotated

import typer

app = typer.Typer(help="Administer the service database (users, tokens).", no_args_is_help=True)


def _session():  # type: ignore[no-untyped-def]
    from paloc_server.config import get_settings
    from paloc_server.db import make_engine, make_sessionmaker, migrate

    settings = get_settings()
    engine = make_engine(settings)
    migrate(engine, settings)
    return make_sessionmaker(engine)()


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
    from paloc_server.auth import issue_token

    if role not in ("admin", "member"):
        raise ConfigError("--role", f"must be admin or member, not {role!r}")
    with _session() as db:
        if crud.user_by_name(db, username):
            raise ConfigError("username", f"user {username!r} already exists")
        user = crud.create_user(db, username, role, password)
        token = issue_token(db, user, token_name)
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
    from paloc_server.auth import issue_token

    with _session() as db:
        user = crud.user_by_name(db, username)
        if user is None:
            raise ConfigError("username", f"no user {username!r}")
        token = issue_token(db, user, name)
        db.commit()
    typer.echo(token)


@app.command("prune-uploads")
def prune_uploads(
    days: Annotated[float, typer.Option("--older-than-days", help="age of unfinished uploads")
                    ] = 7.0,
) -> None:
    """Delete unfinished uploads (rows and part files) older than --older-than-days."""
    from datetime import timedelta

    from sqlalchemy import select

    from paloc_server.config import get_settings
    from paloc_server.models import Upload, utcnow
    from paloc_server.storage import Storage

    storage = Storage(get_settings().storage_path)
    with _session() as db:
        old = db.scalars(select(Upload).where(Upload.state == "uploading",
                                              Upload.created_at < utcnow() - timedelta(days=days)
                                              )).all()
        for upload in old:
            storage.upload_part(upload.id).unlink(missing_ok=True)
            db.delete(upload)
        db.commit()
    typer.echo(f"pruned {len(old)} unfinished uploads")
