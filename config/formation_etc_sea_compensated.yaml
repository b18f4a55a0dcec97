scenario: formation_etc_sea_compensated
description: formation_etc_sea with its remedies - the leader compensates the current (a current observer and tracking in the water frame), the followers steer by integral LOS, every vehicle filters its odometry (an EKF) and each follower tracks the leader's pose before the triggers, and the actuator trigger (97) is on
base: formation_etc_sea.yaml      # 80 bps modem, 10 % loss, 0.2 m/s current, 5 % mismatch, noise
actuator_trigger:
  kind: relative                  # (97) with the thesis's C, D
current_compensation:
  kind: observer                  # auv_control.current_observer
  vehicles: leader                # the followers' integral LOS takes their share
navigation_filter:
  kind: ekf                       # auv_control.navigation; sigmas: the sensor noise's
formation:
  guidance: ilos                  # Borhaug, Pavlov and Pettersen (2008); sigma 0.05 m/s
