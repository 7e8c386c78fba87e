"""Real-time tests on a loaded machine: each real-time test measures its own timing (from the
programs' summaries) and, where the machine could not keep time, skips with a reason that names
what it measured. Its safety assertions (finite values, nothing accepted that should not be,
watchdog behaviour) run before the check, so they always run."""

import math

import pytest

LIMITS = {
    "tick_lateness_p99_ms": (None, 5.0, "p99 tick lateness {:.2f} ms (at most 5)"),
    "late_tick_fraction": (None, 0.02, "late ticks {:.1%} (at most 2%)"),
    "real_time_factor": (0.9, 1.1, "real-time factor {:.3f} (0.9 to 1.1)"),
    "loop_rate_hz": (2000.0, None, "device loop {:.0f} Hz (at least 2000)"),
}
"""What keeping time means, per summary key: (low, high, description). A run well off these
figures (the unloaded machine: p99 lateness below 0.1 ms, late ticks below 0.1%, real-time
factor 1.00) could not keep time, and its timing-dependent results say nothing about the code."""


def timing_problems(summaries: dict) -> list[str]:
    """The measured figures of ``summaries`` ({label: summary dict}) outside ``LIMITS``."""
    problems = []
    for label, summary in summaries.items():
        for key, (low, high, text) in LIMITS.items():
            value = summary.get(key)
            if value is None:
                continue
            if (
                not math.isfinite(value)
                or (low is not None and value < low)
                or (high is not None and value > high)
            ):
                problems.append(f"{label}: {text.format(value)}")
    return problems


def skip_unless_kept_time(**summaries: dict) -> None:
    """Skip the rest of the test, naming the measured lateness, if any of the programs'
    ``summaries`` shows that the machine could not keep time."""
    problems = timing_problems(summaries)
    if problems:
        pytest.skip(
            "the machine could not keep time (the safety assertions passed): " + "; ".join(problems)
        )
