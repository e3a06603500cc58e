"""The audit (:func:`lyapcert.verify.audit`): a search for counterexamples, not a proof."""
