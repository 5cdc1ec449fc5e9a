"""SAMPLE: similarity-based mesh processing (thesis chapter 4)."""
