"""lyapcert's tests, laid out as the package is (docs/development.md, "Tests").

``tests/`` and every folder under it are packages, so that pytest imports each test file by its
dotted name (``tests.verify.falsify.test_audit``: two files may share a base name) and a test
imports the shared helpers as ``from tests.helpers import ...`` whatever the working directory.
"""
