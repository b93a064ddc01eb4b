"""morph: one Soft Actor-Critic agent for re-configurable planar robot arms."""

__version__ = "0.1.0"
