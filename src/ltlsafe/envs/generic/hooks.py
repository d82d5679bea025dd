"""User hooks of a Gymnasium environment: ``module:function`` targets, loaded and checked.

A config names its hooks as ``module:function`` strings (``labelling``, ``abstraction``) or
``module:Class`` strings (``wrappers``). This module imports them and turns every mistake
into a one-line :class:`~ltlsafe.errors.ConfigError` that names the config field and the
target: a module that does not import, an attribute that does not exist or is not
callable, a labelling function that returns something other than a mapping of label names
to Booleans or numbers.

The labelling hook is called once per step as ``labelling(obs, action, info)`` and returns
``{label: value}`` (a Boolean atom or a numeric signal). A function that also has a
parameter named ``env`` is given the *unwrapped* environment as ``env=``, for labels that
neither the observation nor ``info`` carry (MiniGrid's "the agent stands on lava"). The
default (no hook) is ``info["labels"]`` when the environment fills it, else every entry of
``info`` that is a Boolean (an atom) or a real number (a signal).
"""

from __future__ import annotations

import importlib
import inspect
import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ltlsafe.errors import ConfigError, LabelError, LtlsafeError

#: What the labelling returns: label name → Python/numpy bool or real number.
Labels = dict[str, Any]
#: Container types of ``info["labels"]`` read as the names of the atoms that hold (MASA's
#: convention); any other mapping is ``{label: value}``.
NAME_COLLECTIONS = (set, frozenset, list, tuple)
#: The longest user exception text a message quotes (a message stays one readable line).
MAX_QUOTED = 300


def describe_exception(exc: BaseException) -> str:
    """``Type: message`` of a user's exception on one line (long messages are cut)."""
    text = " ".join(str(exc).split())
    if len(text) > MAX_QUOTED:
        text = text[: MAX_QUOTED - 1] + "…"
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def hook_error(field: str, what: str, exc: BaseException) -> LtlsafeError:
    """The one-line error for user code that raised: ``field: what raised Type: message``.

    An :class:`LtlsafeError` the user code raised itself keeps its class and message; any
    other exception becomes a :class:`ConfigError` (the caller chains the original, so
    ``LTLSAFE_DEBUG=1`` shows the user's frames).
    """
    if isinstance(exc, LtlsafeError):
        return exc
    return ConfigError(f"{field}: {what} raised {describe_exception(exc)}")


def load_target(field: str, target: str, *, kind: str = "function") -> Any:
    """The object ``module:name`` names, or a :class:`ConfigError` naming ``field``.

    Args:
        field: The config field, for the message (``labelling``, ``wrappers[0]``).
        target: ``module:name`` (``name`` may be dotted: ``module:Class.method``).
        kind: What is expected (``function`` or ``class``), for the message.
    """
    module_name, sep, attr = str(target).partition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(f"{field}: expected module:{kind}, got {target!r}")
    try:
        obj: Any = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(
            f"{field}: cannot import module {module_name!r} of {target!r}: {exc}"
        ) from None
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(
                f"{field}: {target!r} does not exist (module {module_name!r} has no {attr!r})"
            )
        obj = getattr(obj, part)
    if not callable(obj):
        raise ConfigError(f"{field}: {target!r} is not a {kind} (got {type(obj).__name__})")
    return obj


def wants_env(function: Callable[..., Any]) -> bool:
    """Whether a hook takes the unwrapped environment (a parameter named ``env``)."""
    try:
        return "env" in inspect.signature(function).parameters
    except (TypeError, ValueError):  # a builtin without a signature
        return False


def default_labels(
    obs: Any, action: Any, info: Mapping[str, Any], atoms: Sequence[str] = ()
) -> Labels:
    """``info["labels"]``, else the Boolean and numeric entries of ``info``.

    ``info["labels"]`` may be a mapping ``{label: value}`` or a set (list, tuple) of the
    names of the atoms that hold: each of ``atoms`` (the spec's) is then ``True`` when its
    name is in it and ``False`` otherwise.
    """
    labels = info.get("labels")
    if isinstance(labels, Mapping):
        return dict(labels)
    if isinstance(labels, NAME_COLLECTIONS):
        if not atoms:
            raise ConfigError(
                "labelling: info['labels'] is a collection of atom names, and the atoms to "
                "read from it are those of the spec: give a spec over them"
            )
        held = {str(name) for name in labels}
        return {name: name in held for name in atoms}
    return {
        str(k): v
        for k, v in info.items()
        if isinstance(v, (bool, np.bool_, numbers.Real)) and not str(k).startswith("_")
    }


class Labeller:
    """One step's labels from a hook, checked: the function behind ``labelling``.

    Args:
        target: ``module:function`` of the hook, or ``""`` for :func:`default_labels`.
        atoms: The spec's atoms (the default labelling reads a set of names in
            ``info["labels"]`` as these atoms).

    Raises:
        ConfigError: The hook does not load, or cannot be called as ``(obs, action, info)``.
    """

    def __init__(self, target: str = "", atoms: Sequence[str] = ()) -> None:
        self.target = str(target or "")
        self.atoms = tuple(atoms)
        if self.target:
            self.function: Callable[..., Any] = load_target("labelling", self.target)
            self.source = f"labelling {self.target}"
            check_signature(self.function, self.target)
        else:
            self.function = default_labels
            self.source = (
                "the default labelling (info['labels'], else info's Boolean and numeric keys)"
            )
        self.with_env = wants_env(self.function)

    def __call__(self, obs: Any, action: Any, info: Mapping[str, Any], env: Any) -> Labels:
        """The checked labels of one step (``env``: the unwrapped environment).

        Raises:
            ConfigError: The hook raised (the message quotes its exception) or returned
                something other than labels.
            LabelError: A label's value cannot be recorded.
        """
        try:
            if not self.target:
                out = default_labels(obs, action, info, self.atoms)
            elif self.with_env:
                out = self.function(obs, action, info, env=env)
            else:
                out = self.function(obs, action, info)
        except Exception as exc:  # the user's code: any exception is its own fault
            raise hook_error("labelling", self.target or "the default labelling", exc) from exc
        return check_labels(out, self.source)


def check_signature(function: Callable[..., Any], target: str) -> None:
    """Refuse a labelling hook that cannot take ``(obs, action, info)``."""
    try:
        signature = inspect.signature(function)
    except (TypeError, ValueError):  # no signature to read: the first call will tell
        return
    try:
        if "env" in signature.parameters:
            signature.bind(None, None, None, env=None)
        else:
            signature.bind(None, None, None)
    except TypeError:
        raise ConfigError(
            f"labelling: {target} takes ({', '.join(signature.parameters)}); a labelling hook is called as "
            "(obs, action, info) or (obs, action, info, env) and returns {label: bool | number}"
        ) from None


def check_labels(out: Any, source: str) -> Labels:
    """``out`` as a label mapping, or a :class:`ConfigError` naming ``source``."""
    if not isinstance(out, Mapping):
        raise ConfigError(
            f"{source} returned {type(out).__name__}; expected a mapping label → bool | number"
        )
    labels: Labels = {}
    for name, value in out.items():
        if isinstance(value, np.ndarray) and value.size == 1:
            value = value.reshape(()).item()
        if not isinstance(value, (bool, np.bool_, numbers.Real)):
            raise ConfigError(
                f"{source} returned {value!r} ({type(value).__name__}) for label {name!r}; "
                "expected a bool or a number"
            )
        if isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_)):
            try:
                float(value)
            except OverflowError:
                raise LabelError(
                    f"{source} returned label {name!r} = an integer of {int(value).bit_length()} "
                    "bits, too large for a float (labels are recorded as float64, whose "
                    "magnitude ends near 1.8e308)"
                ) from None
        labels[str(name)] = value
    return labels


def missing_label(source: str, name: str, present: Sequence[str]) -> LabelError:
    """The error for a step whose labels lack ``name`` (the first step had it)."""
    return LabelError(
        f"{source} did not return label {name!r} on a later step; labels returned: "
        f"{', '.join(present) or 'none'} (every step must return the same labels)"
    )


def wrapper_specs(field: str, value: Any) -> list[tuple[str, dict[str, Any]]]:
    """``wrappers`` as ``(module:Class, kwargs)`` pairs, checked for form only.

    Accepted entries: ``"module:Class"``, ``{"module:Class": {kwargs}}`` or
    ``{"class": "module:Class", "kwargs": {...}}``.
    """
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{field}: expected a list of module:Class entries, got {value!r}")
    out: list[tuple[str, dict[str, Any]]] = []
    for i, entry in enumerate(value):
        where = f"{field}[{i}]"
        kwargs: Any
        if isinstance(entry, str):
            target, kwargs = entry, {}
        elif isinstance(entry, Mapping) and "class" in entry:
            target, kwargs = entry["class"], entry.get("kwargs") or {}
        elif isinstance(entry, Mapping) and len(entry) == 1:
            target, kwargs = next(iter(entry.items()))
            kwargs = kwargs or {}
        else:
            raise ConfigError(
                f"{where}: expected 'module:Class', {{'module:Class': {{kwargs}}}} or "
                f"{{class: module:Class, kwargs: {{...}}}}, got {entry!r}"
            )
        if not isinstance(target, str) or ":" not in target:
            raise ConfigError(f"{where}: expected module:Class, got {target!r}")
        if not isinstance(kwargs, Mapping):
            raise ConfigError(f"{where}: the keyword arguments must be a mapping, got {kwargs!r}")
        out.append((target, dict(kwargs)))
    return out
