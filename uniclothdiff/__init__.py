"""uniclothdiff: a versioned study pipeline for diffusion perception and dynamics models of cloth."""

__version__ = "0.1.0"
