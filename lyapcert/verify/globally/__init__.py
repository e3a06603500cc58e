"""The proof on all of ``R^n`` (:func:`lyapcert.verify.certify_global`): each family's global argument, the
general search and the global falsifier.
"""
