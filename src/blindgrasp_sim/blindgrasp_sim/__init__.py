"""pybullet simulation of the right Allegro Hand V4 holding an object, on the driver's topics."""
