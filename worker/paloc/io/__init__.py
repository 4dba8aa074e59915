"""Readers and writers shared by the engine, the evaluator and the service."""
