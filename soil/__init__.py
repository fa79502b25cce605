"""The soil: a plane bonded-particle DEM (numpy and numba only)."""
