"""The vcan test runner: the SocketCAN suite on a real vcan0, in a qemu guest when the host has none."""
