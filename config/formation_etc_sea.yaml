scenario: formation_etc_sea
description: formation_etc at sea - the leader velocity over a Micro-Modem at 80 bps losing 10 % of the packets, a 0.2 m/s cross current, a plant 5 % off the controllers' model, noisy odometry and sonar with dropouts
base: formation_etc_acoustic.yaml
current:
  kind: constant
  speed: 0.2                      # m/s
  direction: 1.5707963267948966   # flows to +y: across the formation's first leg
plant_model:
  scale: {a: 1.05, b: 0.95, c: 1.05, d: 0.95, kappa: 1.05}   # 5 % off, either way
sensor_noise:
  odometry: {x: 0.1, y: 0.1, psi: 0.01, u: 0.02, v: 0.02, r: 0.002}   # sigmas: m, rad, m/s, rad/s
  sonar: {x: 0.5, y: 0.5, psi: 0.02, dropout: 0.05}                    # the followers' sonar of the leader
  seed: 2
