"""``flapping-sil claims``: the paper's claims checked against a parameter set.

Prints a table claim | paper | this model | verdict (or one JSON object per claim with
``--json``) and exits 1 when any claim fails, 2 on bad input.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Sequence

from flapping_sil.analysis.claims import ClaimError, Flights, Verdict, check
from flapping_sil.config import ConfigError
from flapping_sil.models.nimble import load_params


def verdict_record(v: Verdict) -> dict:
    """The JSON form of one verdict."""
    return {"id": v.claim.id, "section": v.claim.section, "paper": v.claim.paper,
            "scenarios": list(v.claim.scenarios), "metric": v.claim.metric,
            "value": v.value if math.isfinite(v.value) else None,   # JSON has no NaN
            "shown": v.shown, "tolerance": v.claim.tolerance, "pass": v.passed}


def markdown_table(verdicts: Sequence[Verdict]) -> str:
    """claim | paper | this model | verdict, one row per claim."""
    rows = ["| claim | paper | this model | tolerance | verdict |", "|---|---|---|---|---|"]
    for v in verdicts:
        paper = f"{v.claim.section}: “{v.claim.paper}”".replace("|", "\\|")
        rows.append(f"| `{v.claim.id}` | {paper} | {v.shown.replace('|', '/')} | "
                    f"{v.claim.tolerance.replace('|', '/')} | {'pass' if v.passed else '**FAIL**'} |")
    return "\n".join(rows) + "\n"


def run_claims(params: Path | None, as_json: bool, ids: Sequence[str] | None, repeats: int | None) -> int:
    try:
        flights = Flights(load_params(params) if params else None, repeats=repeats)
        verdicts = check(flights, ids)
    except (ConfigError, ClaimError) as exc:
        print(f"flapping-sil claims: {exc}", file=sys.stderr)
        return 2
    if as_json:
        for v in verdicts:
            print(json.dumps(verdict_record(v), ensure_ascii=False))
    else:
        print(markdown_table(verdicts), end="")
        failed = [v.claim.id for v in verdicts if not v.passed]
        print(f"\n{len(verdicts) - len(failed)} of {len(verdicts)} claims pass"
              + (f"; failing: {', '.join(failed)}" if failed else ""))
    return 1 if any(not v.passed for v in verdicts) else 0
