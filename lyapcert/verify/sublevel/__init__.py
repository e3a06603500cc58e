"""Regions of attraction (:func:`lyapcert.verify.certify_sublevel`, :func:`lyapcert.verify.largest_sublevel`)."""
