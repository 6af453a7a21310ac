"""A flight's verdict against its mission's [expect] block: PASS, FAIL or LOST.

`fosmc-link compare` prints one per controller and exits 1 unless every one is PASS;
`fosmc-link run` and `report` print the same. Expectations that do not apply to the
controller (summary.json's "expect_not_applicable", experiment/evaluate.py) are shown as
n/a and never make a FAIL.
"""

from __future__ import annotations

from typing import Any

PASS, FAIL, LOST = "PASS", "FAIL", "LOST"


def verdict(summary: dict[str, Any]) -> tuple[str, list[str]]:
    """(PASS | FAIL | LOST, the reasons): LOST when the vehicle left the link's envelope,
    whatever else held; FAIL when an expectation broke; the reasons are the broken
    expectations, one line each (summary.json's "failures")."""
    reasons = [str(f) for f in summary.get("failures", [])]
    if summary.get("vehicle_lost"):
        return LOST, reasons or [f"vehicle lost: {summary['vehicle_lost']}"]
    return (PASS, []) if not reasons else (FAIL, reasons)


def verdict_line(name: str, summary: dict[str, Any], width: int = 0) -> str:
    """'name  PASS' or 'name  FAIL: reason; reason', with the n/a expectations after."""
    word, reasons = verdict(summary)
    line = f"{name:<{width}}  {word}" + (": " + "; ".join(reasons) if reasons else "")
    na = summary.get("expect_not_applicable") or []
    return line + (f" (n/a: {', '.join(na)})" if na else "")
