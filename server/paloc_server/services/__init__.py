"""The service logic the API routes, the workers and the service commands call: tus uploads,
upload inspection, scoring, comparison of runs, the demo content (with its simulator's ground
truth) and a run's quality verdict."""
