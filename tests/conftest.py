"""Shared fixtures. JSBSim plants are cheap (about 20 ms to build), so tests make their own."""
