scenario: three_followers
description: formation_etc with a third follower 10 m behind the leader and a looser communication trigger
base: formation_etc
duration: 200.0
vehicles:
  follower_3: {initial_state: [5, 15, 0.7, 0, 0, 0], offset: [-10, 0]}
communication_trigger:
  A: [0.02, 0.01, 0.01]
