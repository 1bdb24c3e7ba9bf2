"""Checks: sampled machine positions and their poses in, every machine limit held against
each sample; violation spans traced to G-code lines, and the tracking error, out."""
