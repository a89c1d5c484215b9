"""``flapping-sil tune``: the Nimble's pitch PD gains searched against written requirements
(flapping_sil.analysis.tuning), the scenario's gains and the winner side by side, the winner
written as a params file the autopilot node flies."""

from __future__ import annotations

from pathlib import Path

from flapping_sil.analysis.tuning import Evaluation, load_requirements, tune
from flapping_sil.engine.distributed import open_mapper


def _row(name: str, e: Evaluation) -> str:
    met = "yes" if e.meets else "no: " + "; ".join(e.violations)
    return (f"| {name} | {e.kp:.4f} | {e.kd:.4f} | {e.min_damping:.3f} | {e.response_time_s:.3f} | "
            f"{e.overshoot_deg:.2f} | {e.oscillation_deg:.2f} | {met} |")


def run_tune(requirements: Path, out: Path, seed: int, generations: int, population: int,
             scheduler: str | None = None) -> int:
    req = load_requirements(requirements)
    with open_mapper(scheduler, "candidates' flights") as mapper:
        result = tune(req, seed=seed, generations=generations, population=population, mapper=mapper)
    nominal, best = result.nominal, result.best
    header = ("| gains | K_P | K_D [s] | least ζ | step t90 [s] | overshoot [°] | 70° oscillation [°] | meets |\n"
              "|---|---|---|---|---|---|---|---|")
    table = "\n".join([header, _row("scenario's", nominal), _row("tuned", best)])
    finding = (f"K_D {best.kd:.4f} s is {best.kd / nominal.kd:.2f}x the scenario's {nominal.kd:.4f} s"
               if best.meets else "no candidate met every requirement; the best is shown")
    report = (f"# flapping-sil tune: {requirements}\n\n{result.evaluations} candidates in {result.generations} "
              f"generations (differential evolution, seed {seed}); every candidate flew every repeat of "
              f"{req.step.scenario} and {req.fast_flight.scenario} in the batch engine (the worst repeat "
              f"counts).\n\n{table}\n\n{finding}. In the node graph, with the tuned gains from tick 0:\n\n"
              f"    flapping-sil run config/scenarios/{req.fast_flight.scenario}.yaml --params-file "
              f"{out / 'autopilot_params.yaml'}\n")
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.md").write_text(report, encoding="utf-8")
    # the autopilot node's params file: flapping-sil run SCENARIO --params-file out/autopilot_params.yaml
    (out / "autopilot_params.yaml").write_text(
        "# written by flapping-sil tune: the tuned pitch PD gains for the autopilot node\n"
        f"autopilot:\n  ros__parameters:\n    pd.kp: {best.kp!r}\n    pd.kd: {best.kd!r}\n", encoding="utf-8")
    print(report, end="")
    print(f"wrote {out / 'report.md'}, {out / 'autopilot_params.yaml'}")
    return 0 if best.meets else 1


__all__ = ["run_tune"]
