"""Jinja2 URDF templates of planar chains, rendered by :mod:`morph.envs.urdf`."""
