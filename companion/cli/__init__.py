"""Command-line interface (``veg``)."""
