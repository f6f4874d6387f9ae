"""Suite-wide test settings.

Hypothesis runs derandomized: the examples a property test tries are a function of the test,
so a run here and a run in CI on a clean checkout try the same ones (a random seed once found,
in CI only, an oracle's edge case that no run here had tried). Set `HYPOTHESIS_PROFILE=explore`
to search with fresh random examples instead, and add what it finds as `@example`s.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
