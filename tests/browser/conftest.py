"""The closing line .ci/run adds up: "browser: N passed, N failed"."""


def pytest_terminal_summary(terminalreporter):
    stats = terminalreporter.stats
    passed = len(stats.get("passed", []))
    failed = len(stats.get("failed", [])) + len(stats.get("error", []))
    terminalreporter.write_line("browser: %d passed, %d failed" % (passed, failed))
