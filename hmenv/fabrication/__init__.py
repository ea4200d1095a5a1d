"""From design to fabricated beam (placeholder, filled below)."""
