"""Allegro Hand V4 over SocketCAN with python-can: codec, hand session, CAN-level emulator, node."""
