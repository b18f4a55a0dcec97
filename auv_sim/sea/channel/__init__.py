"""Acoustic channel model of the leader-velocity link (pure, no ROS).

The leader broadcasts its body velocity nu = [u, v, r] (Fossen's symbols: surge m/s, sway m/s,
yaw rate rad/s) whenever its trigger fires. With ``kind: ideal`` every broadcast reaches every
follower one step later, unquantised and never lost (the thesis's link). With
``kind: acoustic`` it goes through a half-duplex acoustic modem:

Modules: :mod:`~auv_sim.sea.channel.config` (``channel:``, modem presets, loss models),
:mod:`~auv_sim.sea.channel.encoding` (DCCL-like encoding of the velocity),
:mod:`~auv_sim.sea.channel.kernels` (the timing, half duplex and losses as plain functions on
flat state, compiled by the batched engine), :mod:`~auv_sim.sea.channel.link`
(:class:`.AcousticLink` and what it reports). Their public names are here too.
"""
from __future__ import annotations

from auv_sim.sea.channel.config import MODEM_PRESETS, ChannelConfig, LossConfig
from auv_sim.sea.channel.encoding import (DecodedBroadcast, EncodingConfig, FieldBounds,
                                          dccl_index, dccl_value)
from auv_sim.sea.channel.kernels import TIME_EPS, draws_per_frame, link_range
from auv_sim.sea.channel.keys import ChannelError
from auv_sim.sea.channel.link import (AcousticLink, ChannelCounters, Delivery, Loss,
                                      Transmission, channel_record, link_counters,
                                      transmissions)

__all__ = ['MODEM_PRESETS', 'TIME_EPS', 'AcousticLink', 'ChannelConfig', 'ChannelCounters',
           'ChannelError', 'DecodedBroadcast', 'Delivery', 'EncodingConfig', 'FieldBounds',
           'Loss', 'LossConfig', 'Transmission', 'channel_record', 'dccl_index', 'dccl_value',
           'draws_per_frame', 'link_counters', 'link_range', 'transmissions']
