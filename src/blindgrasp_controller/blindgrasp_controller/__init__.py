"""The paper's robust blind-grasping controller and the conventional baseline for the Allegro V4."""
