"""DVC stage entry points: `python -m stages.<name>` reads params, calls `pasture`, writes outputs."""
