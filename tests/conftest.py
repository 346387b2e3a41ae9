"""Hypothesis profiles: `ci` (default) keeps the suite fast; HYPOTHESIS_PROFILE=deep runs long."""

import os

from hypothesis import HealthCheck, settings

# ci draws the same examples every run (derandomize), so CI's verdict does not depend on luck;
# deep explores afresh each time.
settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("deep", max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def pytest_collection_modifyitems(config, items):
    """The fuzz suite's cases that still break the input rule (tests/fuzz_known_open.txt,
    one test id a line): expected failures until fixed, reported as XPASS once they pass."""
    import pathlib

    import pytest

    listed = pathlib.Path(__file__).with_name("fuzz_known_open.txt")
    known = {line.strip() for line in listed.read_text().splitlines() if line.strip() and not line.startswith("#")}
    for item in items:
        if item.nodeid.split("::", 1)[-1] in known:
            item.add_marker(pytest.mark.xfail(reason="known violation of the input rule, open in issue 7", strict=False))
