"""A toy third engine for tests/test_engine_registry.py, as a user would add one: this folder
(engine.py declares it, adapter.py maps the model onto it) plus one registry line."""
