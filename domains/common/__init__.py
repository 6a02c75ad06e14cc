"""Shared symbolic vocabulary and actions: object types, pick/place, hold, the vise, fixturing."""
