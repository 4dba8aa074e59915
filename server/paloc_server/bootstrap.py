"""The first admin of a fresh deployment, from ``PALOC_ADMIN_USERNAME``/``_PASSWORD``.

A new lab's ``docker compose up`` should end at a sign-in page it can use, without a
``paloc admin create-user`` step inside a container. The user is created once, when the API
starts and no user of that name exists; a later change of the variables never touches an
existing account (passwords are changed in the service, not by redeploying).
"""

from __future__ import annotations

import logging

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from paloc_server import crud
from paloc_server.core.config import Settings

log = logging.getLogger("paloc_server")


def ensure_admin(sessions: sessionmaker[Session], settings: Settings) -> bool:
    """Create the configured admin if missing; True if it was created now."""
    username = settings.admin_username
    if not username:
        return False
    password = settings.admin_password.get_secret_value() if settings.admin_password else None
    with sessions() as db:
        if crud.user_by_name(db, username=username) is not None:
            return False
        crud.create_user(db, username=username, role="admin", password=password or None)
        try:
            db.commit()
        except IntegrityError:  # another API replica created it at the same moment
            db.rollback()
            return False
    log.info("created admin user %s (PALOC_ADMIN_USERNAME)", username)
    return True
