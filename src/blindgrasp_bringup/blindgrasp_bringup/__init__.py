"""The blindgrasp node graph as data, and the launch files built from it."""
