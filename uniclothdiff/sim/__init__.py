"""Cloth physics: projective dynamics, contact, self-collision, SAPIEN rigid world, episodes."""
