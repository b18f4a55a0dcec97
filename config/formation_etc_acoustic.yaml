scenario: formation_etc_acoustic
description: formation_etc with the leader velocity over a WHOI Micro-Modem at its FSK rate 0 (80 bps, 32-byte frames, 3.2 s on air) losing 10 % of the packets
base: formation_etc.yaml
channel:
  kind: acoustic
  modem: micromodem_rate0         # 80 bps, 32-byte frame (auv_sim.channel.MODEM_PRESETS)
  loss:
    model: bernoulli
    p: 0.1                        # per packet and follower
  seed: 1
