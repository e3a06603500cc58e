"""``lyapcert bench``: the energy comparison over (energy, shape, seed) cells, and its tables."""
