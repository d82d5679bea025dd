"""Hooks of the worked examples of docs/own_env.md (MiniGrid), importable as ``module:function``."""
