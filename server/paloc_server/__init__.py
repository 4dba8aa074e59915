"""PALoc-GT web service: a thin REST shell over the engine and the evaluation modules.

The API stores uploads and run requests; computation happens in ``paloc_server.jobs`` workers,
which share the database (the source of truth for run state) and the storage root.
"""
