"""The installed ``paloc`` command: the core's typer app plus the service commands.

The core (``paloc.cli``) knows nothing of the service; this module adds ``serve``, ``worker``,
``submit``, ``score``, ``admin`` and ``benchmark`` to the same app, so one command offers
everything.
"""

from __future__ import annotations

from paloc import cli as core
from paloc_server.commands import admin, benchmark, score, serve, submit, worker

app = core.app
app.command("serve")(serve.serve)
app.command("worker")(worker.worker)
app.command("submit")(submit.submit)
app.command("score")(score.score)
app.add_typer(admin.app, name="admin")
app.add_typer(benchmark.app, name="benchmark")

# ``paloc --help`` lists the commands in the order it always has: the service's after eval-map
_service = app.registered_commands[-4:]
del app.registered_commands[-4:]
_at = 1 + next(i for i, c in enumerate(app.registered_commands) if c.name == "eval-map")
app.registered_commands[_at:_at] = _service


def main() -> None:
    """Entry point of the ``paloc`` script (exit codes as ``paloc.cli.main``)."""
    core.main(app)


if __name__ == "__main__":
    main()
