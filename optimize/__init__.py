"""Pre-tension and link timing optimisation; see issue 5."""
