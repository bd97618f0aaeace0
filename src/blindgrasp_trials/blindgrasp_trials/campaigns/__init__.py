"""What to run: trial specifications and the named suites (suites), the robustness sweep (sweep)."""
