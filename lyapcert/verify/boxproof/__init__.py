"""The proof on a box (:func:`lyapcert.verify.certify`): interval branch and bound over ``D`` minus ``B(r_min)``."""
