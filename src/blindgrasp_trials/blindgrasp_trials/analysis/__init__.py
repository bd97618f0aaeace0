"""Pure analysis of recorded trials (no rclpy): metrics, plots, summaries, reports, provenance."""
