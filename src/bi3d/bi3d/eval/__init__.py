"""Episode bookkeeping, closed-loop and replay metrics, reports."""
