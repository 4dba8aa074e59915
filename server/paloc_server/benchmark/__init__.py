"""Benchmarks (suites) for dataset maintainers: sequences with public or hidden ground truth,
submissions of one trajectory per sequence, their scores and the leaderboards."""
