"""The bottom of the core: the project's errors and the checks every validator uses.

One way of failing for every section of a scenario (the scenario's own, the channel's,
the current's, the sensors'): a :class:`KeyContext` knows where each key came from (file,
base or ``--set``), and ``check_*`` raise its error class with a message that names file,
key and value, e.g. ``formation.yaml: key 'current.speed' = -1: must be >= 0``.

No import of the project: everything else may import this module.
"""
from __future__ import annotations

import copy
import math


class AuvEtcError(Exception):
    """Base class of every error this project raises on purpose."""


class ScenarioError(AuvEtcError):
    """A scenario file or override is invalid; the message names file, key and value."""


#: A key absent from its mapping (``mapping.get(key, MISSING)``).
MISSING = object()


class KeyContext:
    """Where the tree came from, to name file, key and value in every message.

    ``origins`` maps dotted keys (``gains.k_u``, ``actuator_trigger.C[0]``) to the file or
    ``--set`` that gave them (the scenario's layer merge); a key not in it takes the origin of
    its nearest ancestor that is, else ``source``.
    """

    def __init__(self, source: str, origins: dict[str, str] | None = None, *,
                 error: type[ScenarioError] | None = None):
        self.source = source or '<scenario>'
        self.origins = origins or {}
        self.error = error or ScenarioError

    def raising(self, error: type[ScenarioError]) -> 'KeyContext':
        """The same provenance, failing with ``error`` (a section's own error class)."""
        other = copy.copy(self)
        other.error = error
        return other

    def origin(self, key: str) -> str:
        while key:
            if key in self.origins:
                return self.origins[key]
            cut = max(key.rfind('.'), key.rfind('['))
            if cut <= 0:
                break
            key = key[:cut]
        return self.source

    def fail(self, key: str, value, why: str):
        shown = '<missing>' if value is MISSING else repr(value)
        origin = self.origin(key)
        prefix = f'{origin}: ' if origin else ''
        raise self.error(f'{prefix}key {key!r} = {shown}: {why}')


def key_context(source: str | None = None, *, error: type[ScenarioError] = ScenarioError
                ) -> KeyContext:
    """Where a section's keys come from, for a validator given no scenario context
    (``auv_sim.sea.current``, ``auv_sim.sea.sensors``, ``auv_sim.sea.channel``): its messages then read like every other
    section's, ``<source>: key 'current.speed' = -1: must be >= 0``. No source: no prefix.

    The section validators take this context (or the scenario's own, which names the file,
    base or ``--set`` of each key) and check with :func:`check_mapping`,
    :func:`check_number` and :func:`check_integer`: one way of failing for every section.
    """
    ctx = KeyContext(source or '', error=error)
    ctx.source = source or ''
    return ctx


#: Callables that every :func:`check_mapping` calls with ``(key, allowed)`` before it
#: checks, so that :mod:`auv_sim.scenario.keys` learns from the validators themselves which
#: keys each section accepts. Empty except while that module records.
MAPPING_OBSERVERS: list = []


def check_mapping(ctx: KeyContext, key: str, value, allowed: tuple[str, ...]) -> dict:
    """``value`` is a mapping (required) whose keys are all among ``allowed``."""
    for observe in MAPPING_OBSERVERS:
        observe(key, tuple(allowed))
    if value is MISSING:
        ctx.fail(key, value, 'required (in this file or a base)')
    if not isinstance(value, dict):
        ctx.fail(key, value, 'must be a mapping')
    for k in value:
        if not isinstance(k, str) or k not in allowed:
            sub = f'{key}.{k}' if key else str(k)
            ctx.fail(sub, value[k], f'unknown key (allowed here: {", ".join(allowed)})')
    return value


def check_number(ctx: KeyContext, key: str, value, *, low=None, low_open=False,
                 high=None) -> float:
    """A finite number (required, not a bool) within ``[low, high]`` (``low_open``:
    ``> low``); as float."""
    if value is MISSING:
        ctx.fail(key, value, 'required')
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        ctx.fail(key, value, 'must be a number')
    x = float(value)
    if not math.isfinite(x):
        ctx.fail(key, value, 'must be finite')
    if low is not None and (x <= low if low_open else x < low):
        ctx.fail(key, value, f'must be {">" if low_open else ">="} {low:g}')
    if high is not None and x > high:
        ctx.fail(key, value, f'must be <= {high:g}')
    return x


def check_integer(ctx: KeyContext, key: str, value, *, low: int = 0, what: str = '') -> int:
    """An int (not a bool) >= ``low``; ``what`` is added to the message."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        ctx.fail(key, value, f'must be an integer >= {low}{what}')
    return value


def join_key(prefix: str, key) -> str:
    """The dotted key path ``prefix.key``: ``key`` alone at the top level, ``prefix`` alone
    for the section itself (``key`` empty)."""
    return '.'.join(p for p in (prefix, str(key)) if p)


def check_vector(ctx: KeyContext, key: str, value, n: int | tuple[int, ...], **bounds
                 ) -> tuple[float, ...]:
    """A list of ``n`` (or any size in ``n``) numbers, each checked by
    :func:`check_number` with ``bounds``."""
    sizes = (n,) if isinstance(n, int) else n
    if value is MISSING:
        ctx.fail(key, value, 'required')
    if not isinstance(value, (list, tuple)) or len(value) not in sizes:
        ctx.fail(key, value, f'must be a list of {" or ".join(map(str, sizes))} numbers')
    return tuple(check_number(ctx, f'{key}[{i}]', x, **bounds) for i, x in enumerate(value))


def check_string(ctx: KeyContext, key: str, value, choices: tuple[str, ...] | None = None
                 ) -> str:
    """A string, one of ``choices`` when given."""
    if not isinstance(value, str):
        ctx.fail(key, value, 'must be a string')
    if choices is not None and value not in choices:
        ctx.fail(key, value, f'must be one of {", ".join(choices)}')
    return value
