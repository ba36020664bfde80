"""Reusable checks and hypothesis strategies for hedgehog extensions (plugins test themselves with these)."""
