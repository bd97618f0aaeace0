"""Pure Allegro Hand V4 CAN codec: ids, frames in both directions, conversions and clamps.

Import from the module that defines a name: ``ids`` (arbitration ids, device-id arithmetic),
``codec`` (every frame in both directions, ``DecodeError`` reasons, the counting ``FrameDecoder``),
``conversions`` (encoder counts ↔ rad, N·m ↔ PWM, the per-joint PWM clamps), ``bus_errors``
(SocketCAN error frames and the bus state).
"""
