"""Job runner: huey tasks that carry only a run id; the ``runs`` table holds the truth.

``claim`` leases a run atomically, ``runner`` computes it in a child process group while
heartbeating, ``reaper`` re-queues runs whose worker died, ``consumer`` is ``paloc worker``.
"""
