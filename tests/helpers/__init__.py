"""Helpers shared by the tests (``pythonpath = ["tests"]`` in pyproject.toml makes this
package importable as ``helpers``): random chains, formula strategies, model files, a
scripted core, and cached baseline runs."""
