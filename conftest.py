"""pytest set-up shared by the test files: in CI, a skipped test is a failed test.

Tests that need a test-only oracle (Gymnasium, POT, SciPy, nbclient, ...) skip with their
reason when it is not installed, so a student with numpy and matplotlib alone can run the
rest. `.ci/run` installs every oracle and sets SMMOTIL_NO_SKIP=1; then any skip (a missing
or broken oracle, a platform condition) is reported as a failure, so CI cannot go green
with part of the suite silently left out. Each test file also runs without this file.
"""

import os

import pytest

NO_SKIP = os.environ.get("SMMOTIL_NO_SKIP") == "1"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if NO_SKIP and report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = "failed"
        report.longrepr = f"skipped under SMMOTIL_NO_SKIP=1 (every oracle must be present): {reason}"
