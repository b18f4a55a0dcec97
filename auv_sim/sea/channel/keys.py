"""The ``channel:`` section's key checks: the scenario's (:mod:`auv_sim.validation`), each
key named with its path under ``channel`` and failing with :class:`.ChannelError`."""
from __future__ import annotations

from dataclasses import dataclass

from auv_sim.validation import (ScenarioError, check_integer, check_mapping, check_number,
                                join_key, key_context)


class ChannelError(ScenarioError):
    """A ``channel:`` section is invalid; the message names the key path and value."""


@dataclass(frozen=True)
class _Where:
    """The scenario's key context (file, base or ``--set`` of each key) and the section's
    key path: the checks of :func:`auv_sim.validation.key_context`, one way of failing."""

    ctx: object
    section: str

    @classmethod
    def of(cls, where: str, source: str | None, ctx) -> '_Where':
        return cls((ctx or key_context(source)).raising(ChannelError), where)

    def key(self, key: str) -> str:
        # a prefix such as 'loss.' names the sub-section
        return join_key(self.section, key.rstrip('.'))


def _fail(where: _Where, key: str, value, why: str):
    where.ctx.fail(where.key(key), value, why)


def _number(where: _Where, key, value, *, low=None, high=None, low_open=False,
            integer=False):
    if integer:
        check_integer(where.ctx, where.key(key), value, low=low or 0)
        if high is not None and value > high:
            _fail(where, key, value, f'must be <= {high}')
        return int(value)
    return check_number(where.ctx, where.key(key), value, low=low, high=high,
                        low_open=low_open)


def _check_keys(where: _Where, prefix, mapping, allowed):
    check_mapping(where.ctx, where.key(prefix), mapping, tuple(allowed))
