"""From run folders to fitted lumped models, error tables and plots (SPEC 4.2)."""
