scenario: formation_10
description: Ten followers in a wedge 5 m apart behind the leader, both ETCs on
base: formation_etc.yaml          # the file beside this one: the leader, its path, the joint link trigger
actuator_trigger:
  kind: relative                  # (97) with the thesis's C, D (thesis.yaml)
vehicles:                         # formation_etc's two followers go; the shape makes ten
  follower_1: null
  follower_2: null
formation:
  shape: {kind: wedge, followers: 10, spacing: 5.0, scatter: 1.0, seed: 0}
