"""How many hypothesis examples a property or fuzz test draws: the count written at the test in CI
and by default, a tenth (at least 3) with ``HYPOTHESIS_PROFILE=dev``, the fast lane's profile."""

import os


def examples(n: int) -> int:
    if os.environ.get("HYPOTHESIS_PROFILE") == "dev" and not os.environ.get("CI"):
        return max(3, n // 10)
    return n
