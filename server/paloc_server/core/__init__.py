"""Settings, database, security, storage and logs: what the API, the workers and the CLI
commands of the service share (as the FastAPI full-stack template's ``app/core``)."""
