"""Hypothesis profiles: `ci` (default) keeps the suite fast; HYPOTHESIS_PROFILE=deep runs long."""

import os

from hypothesis import HealthCheck, settings

# ci draws the same examples every run (derandomize), so CI's verdict does not depend on luck;
# deep explores afresh each time.
settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("deep", max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

