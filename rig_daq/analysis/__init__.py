"""From run folders to fitted lumped models, error tables and plots (spec §4.2)."""
