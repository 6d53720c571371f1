"""TDA-Track: prompt-driven temporal domain adaptation for nighttime UAV tracking."""

__version__ = "0.1.0"
