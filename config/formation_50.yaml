scenario: formation_50
description: Fifty followers in a 4 m grid of 5 rows of 10 behind the leader, both ETCs on
base: formation_10.yaml           # the file beside this one
formation:
  shape: {kind: grid, followers: 50, spacing: 4.0, columns: 10, scatter: 0.5, seed: 0}
