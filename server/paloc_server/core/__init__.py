"""Settings, database, security, storage, logs and child processes that die with their
parent: what the API, the workers and the CLI commands of the service share (as the FastAPI
full-stack template's ``app/core``). It imports nothing else of the service."""
