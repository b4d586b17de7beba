"""Virtual benches: simulated plants with their real imperfections (see base.Plant)."""
