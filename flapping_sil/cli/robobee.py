"""``flapping-sil robobee-envelope``: the RoboBee's flight envelopes and mode maps."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Sequence

from flapping_sil.analysis.robobee_envelope import DIRECTIONS, check_grid, flight_envelope, write_envelope
from flapping_sil.models import robobee as rb


def envelope(out: Path, params: Path | None, speeds: Sequence[float], climbs: Sequence[float],
             with_modes: bool, directions: Sequence[str]) -> int:
    from tqdm import tqdm

    check_grid(speeds, climbs)
    unknown = [d for d in directions if d not in DIRECTIONS]
    if unknown:
        raise ValueError(f"direction {unknown[0]!r} is not one of {', '.join(DIRECTIONS)}")
    model = rb.default_model() if params is None else rb.load_model(params)
    for direction in directions:
        with tqdm(total=len(speeds) * len(climbs), unit="set point", desc=direction, file=sys.stderr) as bar:
            def progress(done: int, total: int) -> None:
                bar.update(done - bar.n)

            env = flight_envelope(model, speeds, climbs, direction, with_modes=with_modes, progress=progress)
        paths = write_envelope(env, out)
        print(paths[1].read_text(encoding="utf-8"), end="")
        for climb in (0.0, 90.0, -90.0):
            if min(abs(c - climb) for c in climbs) < 1e-9:
                print(f"{direction}: largest grid speed with a set point inside the envelope at "
                      f"γ* = {climb:g}°: {env.max_speed(climb):g} m/s")
        print("wrote " + ", ".join(str(p) for p in paths) + "\n")
    return 0
