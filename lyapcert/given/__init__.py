"""Certificates for a given system ``x' = f(x)``: the registry of peer systems, their true regions."""
