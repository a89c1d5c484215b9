"""``flapping-sil robobee-envelope``: the RoboBee's longitudinal envelope and mode map."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Sequence

from flapping_sil.analysis.robobee_envelope import check_grid, longitudinal_envelope, write_envelope
from flapping_sil.models import robobee as rb


def envelope(out: Path, params: Path | None, speeds: Sequence[float], climbs: Sequence[float],
             with_modes: bool) -> int:
    from tqdm import tqdm

    check_grid(speeds, climbs)
    model = rb.default_model() if params is None else rb.load_model(params)
    with tqdm(total=len(speeds) * len(climbs), unit="set point", file=sys.stderr) as bar:
        def progress(done: int, total: int) -> None:
            bar.update(done - bar.n)

        env = longitudinal_envelope(model, speeds, climbs, with_modes=with_modes, progress=progress)
    paths = write_envelope(env, out)
    print((out / "envelope.md").read_text(encoding="utf-8"), end="")
    for climb in (0.0, 90.0, -90.0):
        if min(abs(c - climb) for c in climbs) < 1e-9:
            print(f"largest speed inside the envelope at γ* = {climb:g}°: {env.max_speed(climb):g} m/s")
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0
