"""Demo data: keypose extraction (and, later, bag <-> dataset conversion)."""
