"""The dynamics model (12 masses, 34 coordinates); see issue 3."""
