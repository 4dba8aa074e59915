"""Service subcommands of the ``paloc`` CLI (serve, worker, admin, submit, score), one per
module; ``paloc_server.cli`` adds them to the core's typer app."""
