"""util/stats.py: the Wilson interval and the one way a success rate is written."""

from avoidcli.util.stats import format_group, format_rate, wilson_interval


def test_wilson_interval():
    lo, hi = wilson_interval(20, 20)
    assert hi == 1.0 and 0.8 < lo < 0.85
    lo, hi = wilson_interval(0, 3)
    assert lo == 0.0 and 0.5 < hi < 0.6
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_every_report_writes_a_rate_the_same_way():
    assert format_rate(5, 20) == "5/20 (25%, 95% CI 11-47%)"
    assert format_rate(500, 500, 1) == "500/500 (100.0%, 95% CI 99.2-100.0%)"
    assert format_group({"successes": 17, "worlds": 20, "success_rate": 0.85}) == "17/20 (85%, 95% CI 64-95%)"
    assert format_group(None) == "-"
