"""The one YAML reader of configs: safe, bounded, and JSON-shaped.

Every config ltlsafe reads (training configs, sweep files, ``--set`` values) goes through
:func:`load_yaml`, which adds three refusals to PyYAML's ``SafeLoader``:

- **alias bombs**: aliases may make a short file stand for an enormous document (ten lines
  of "billion laughs" expand to 10⁹ strings, and the first ``json.dumps`` or deep copy of
  the config takes minutes and gigabytes). The composed document is measured before
  anything is built from it: more than :data:`MAX_NODES` nodes once expanded, and more than
  :data:`MAX_EXPANSION` times the nodes written, is refused; so is an alias inside the node
  it names (a document that contains itself);
- **values JSON cannot hold**: a config is saved as ``config.json`` (and ``cell.json``), so
  YAML's dates and timestamps (``2024-01-01``), sets (``!!set``) and binary data
  (``!!binary``) are refused, naming the field, instead of failing later as "not JSON
  serializable";
- **nesting deeper than the parser's stack** is refused instead of crashing it.

Errors are :class:`~ltlsafe.errors.ConfigError` with one line starting with the caller's
``source`` (the file, or ``--set KEY``); malformed YAML still raises ``yaml.YAMLError``,
which the callers word themselves.
"""

from __future__ import annotations

import datetime as _dt
from typing import Any

import yaml

from ltlsafe.errors import ConfigError

#: Expanded document size (nodes) past which a disproportionate expansion is refused.
MAX_NODES = 100_000
#: How many times the written nodes an expanded document may count (with MAX_NODES).
MAX_EXPANSION = 10


def load_yaml(text: str, source: str, *, field: str = "") -> Any:
    """The document in ``text``, built by a safe loader after the checks above.

    Args:
        text: The YAML text.
        source: What the text is, for messages (``"config: configs/x.yaml"``, ``"--set lr"``).
        field: The dotted key the document sits at (``--set env_options.seed=…``), so a
            refused value is named by its full key.

    Returns:
        The document (``None`` for an empty one).

    Raises:
        ConfigError: An alias bomb, a document that contains itself, nesting too deep to
            read, or a value JSON cannot hold (date, set, binary).
        yaml.YAMLError: The text is not YAML.
    """
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_size(node, source)
        data = loader.construct_document(node)
    except RecursionError:
        raise ConfigError(f"{source}: the YAML is nested too deeply to read") from None
    finally:
        loader.dispose()
    _check_values(data, source, field)
    return data


def _check_size(root: yaml.Node, source: str) -> None:
    """Refuse a node graph whose expansion is disproportionate, or that contains itself."""
    sizes: dict[int, int] = {}  # id(node) → nodes once its aliases are expanded
    on_path: set[int] = set()
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:  # iterative: a deep document must not exhaust the interpreter's stack
        node, children_done = stack.pop()
        key = id(node)
        if children_done:
            on_path.discard(key)
            sizes[key] = 1 + sum(sizes[id(child)] for child in _children(node))
            if sizes[key] > MAX_NODES and sizes[key] > MAX_EXPANSION * len(sizes):
                raise ConfigError(
                    f"{source}: its YAML aliases (*name) expand to more than {MAX_NODES:,} "
                    f"values, far more than the file writes (an alias bomb?); write the "
                    f"values out, or use fewer aliases"
                )
            continue
        if key in sizes:
            continue
        if key in on_path:
            raise ConfigError(
                f"{source}: a YAML alias (*name) refers to a node that contains it; a "
                f"config cannot contain itself"
            )
        on_path.add(key)
        stack.append((node, True))
        stack.extend((child, False) for child in _children(node) if id(child) not in sizes)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return []


def _check_values(data: Any, source: str, field: str) -> None:
    """Refuse values that ``config.json`` could not hold, naming their dotted field."""
    stack: list[tuple[Any, str]] = [(data, field)]
    while stack:
        value, where = stack.pop()
        if isinstance(value, dict):
            for key, item in value.items():
                inner = f"{where}.{key}" if where else str(key)
                if key is not None and not isinstance(key, (str, int, float, bool)):
                    problem = _not_json(key) or f"a {type(key).__name__}"
                    raise ConfigError(f"{source}: the key of field {inner!r} is {problem}")
                stack.append((item, inner))
        elif isinstance(value, list):
            stack.extend((item, f"{where}[{i}]") for i, item in enumerate(value))
        else:
            problem = _not_json(value)
            if problem:
                name = f"field {where!r}" if where else "the value"
                raise ConfigError(f"{source}: {name} is {problem}")


def _not_json(value: Any) -> str:
    """Why ``value`` cannot go into JSON, as the end of a sentence ('' when it can)."""
    if isinstance(value, (_dt.date, _dt.datetime)):
        return (
            f"a YAML date ({value.isoformat()}), which a config cannot hold; put it in quotes "
            f"to keep it as text"
        )
    if isinstance(value, (set, frozenset)):
        return "a YAML set (!!set), which a config cannot hold; write a list instead"
    if isinstance(value, (bytes, bytearray)):
        return "binary data (!!binary), which a config cannot hold; write text instead"
    return ""


__all__ = ["MAX_EXPANSION", "MAX_NODES", "load_yaml"]
