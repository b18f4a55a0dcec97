"""The combinations of the control options that do not hold their formation, as warnings.

The combination matrix (doc/reference/combinations.md, ``bench/combinations.py``: every
combination of ``formation.guidance``, ``current_compensation``, ``navigation_filter``,
``actuator_trigger.kind``, ``communication_trigger.signal`` and
``communication_trigger.kind`` on formation_etc, formation_etc_sea and
formation_stabilize) finds the families below over its bound
(:func:`auv_sim.study.combinations.error_bound`). A run of one of them goes on, and its
summary's ``warnings`` say so: the keys, the worst follower's mean slot error after 150 s
measured there, and why. ``test/test_option_warnings.py`` runs cells of each family and
of the others, so that a warning stays true and no other combination goes over its bound
unwarned.

A formation that stops at a goal (its slots are the stations,
:attr:`auv_sim.scenario.schema.Scenario.formation_goal`) holds with every combination: no
warning applies to it.
"""
from __future__ import annotations

__all__ = ['WARNINGS', 'option_warnings']


def _options(tree: dict) -> dict | None:
    """The options the rules read, from a scenario tree (``RunRecord.meta['scenario']``,
    :func:`auv_sim.scenario.scenario_to_dict`); None without followers or a tree."""
    if not isinstance(tree, dict):
        return None
    vehicles = tree.get('vehicles') or {}
    if not any(isinstance(v, dict) and v.get('offset') is not None
               for v in vehicles.values()):
        return None
    get = lambda section, key, default: (tree.get(section) or {}).get(key, default)  # noqa: E731
    return {'guidance': get('formation', 'guidance', 'los'),
            'signal': get('communication_trigger', 'signal', 'measured'),
            'current': get('current', 'kind', 'none') != 'none',
            'filter': get('navigation_filter', 'kind', 'none'),
            'goal': get('reference', 'kind', 'trajectory') == 'goal'}


#: (applies, text): each family the matrix finds over its bound.
WARNINGS = (
    (lambda o: o['guidance'] == 'slot' and o['signal'] == 'measured',
     'formation.guidance=slot with communication_trigger.signal=measured: the leader\'s '
     "start-up turn, sampled, reaches the follower's controller as its reference's turn "
     'rate and kills its excitation h of (58) for good, so that nothing corrects its '
     'lateral error later: 2.5 to 3.9 m mean slot error after 150 s on formation_etc, '
     '1.3 to 24 m at sea (doc/reference/combinations.md); '
     'communication_trigger.signal=reference holds (0.06 to 0.11 m in calm water)'),
    (lambda o: o['guidance'] == 'slot' and o['signal'] == 'reference' and o['current'],
     'formation.guidance=slot in a current: the slot reference moves with the leader\'s '
     "velocity, not with the slot's over ground in the current, and the tracking law has no "
     "integral action to take out the current's push (the same sea without its current: "
     '0.09 / 0.12 m): 0.67 to 1.5 m mean slot error after 150 s on formation_etc_sea, '
     '9.2 to 9.9 m with every vehicle compensating, for reasons not yet understood '
     '(doc/reference/combinations.md); formation.guidance=ilos holds (0.18 to 0.40 m)'),
    (lambda o: o['guidance'] != 'slot' and o['filter'] != 'none'
     and o['signal'] == 'reference' and o['current'],
     'navigation_filter.kind=ekf with communication_trigger.signal=reference in a current: '
     "the follower's leader tracker predicts with the reference's velocity, which misses "
     'the current, and trusts that prediction over the sonar: 0.64 to 1.52 m mean slot '
     'error after 150 s on formation_etc_sea (doc/reference/combinations.md); the measured '
     'signal holds (0.23 to 0.44 m)'),
)


def option_warnings(tree: dict) -> list[str]:
    """The summary's warnings for the run's combination of options (empty for one that
    holds, or without followers)."""
    o = _options(tree)
    if o is None or o['goal']:
        return []
    return [text for applies, text in WARNINGS if applies(o)]
