"""Cases tried per property-based surface in this test session (printed at the end)."""

from collections import Counter

CASES = Counter()
