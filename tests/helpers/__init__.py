"""What several test files share (servers, stand-in engines, synthetic bags and runs, the
browser driver), imported as ``helpers.*``: test files never import each other.

``tests/`` is on ``sys.path`` (pytest's ``pythonpath``; the service's child processes get it
in ``PYTHONPATH``, so ``PALOC_ENGINE=helpers.service:paced_engine`` resolves there too).
"""
