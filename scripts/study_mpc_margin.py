"""Study of the MPC's margin: T = (1 + margin) T* against validation's verdict and success rate.

For each margin (default 0 to 5 %), the MPC serve (``--controller mpc --margin m``) is
validated exactly as ``badminton validate --controller mpc --margin m`` does (nominal
serve, every sweep, 300 serves under validation's combined mismatch distribution, seed
0): the combined success rate with its 95 % Wilson interval, the sweeps that fail, and
the verdict. Writes ``margin.csv`` and ``margin.png`` (success rate and interval over
the margin, with the required lower bound 0.98 of issue 11 and validation's 0.9) to
``--out`` (default ``runs/mpc_margin``) and prints the table and the smallest margin
that passes every sweep with a Wilson lower bound >= 0.98.

    python scripts/study_mpc_margin.py [--margins 0,0.005,...] [--serves 300] [--out DIR]
"""

from __future__ import annotations

import argparse
import csv
from dataclasses import replace
from pathlib import Path

from badminton_twin.controllers import ControllerSpec
from badminton_twin.validation import ValidationSettings, validate_controller

REQUIRED_LOWER = 0.98  #: issue 11: at most one failure in 300 serves


def run(margins: list[float], serves: int, workers: int | None) -> list[dict]:
    rows = []
    for m in margins:
        spec = ControllerSpec(f"mpc_{m:g}", "mpc", None, (("margin", m),))
        s = replace(ValidationSettings(), random_serves=serves)
        rep = validate_controller(spec, s, workers=workers, keep_worst=False)
        mpc = rep.validated_controller
        failing = [name for name, sw in rep.sweeps.items() if not all(sw["passed"])]
        lo, hi = rep.success_interval
        sweep_margins = [c.margin for c in rep.checks if c.name.startswith("sweep:") and c.margin is not None]
        rows.append(
            {
                "margin": m,
                "motion_time_s": mpc.motion_time_s,
                "plan_time_s": mpc.plan_steps * mpc.control_dt_s,
                "successes": round(rep.success_rate * rep.n_random),
                "serves": rep.n_random,
                "success_rate": rep.success_rate,
                "wilson_low": lo,
                "wilson_high": hi,
                "sweeps_failing": ";".join(failing),
                "min_sweep_margin": min(sweep_margins) if sweep_margins else None,
                "validate_passed": rep.passed,
                "passes_issue11": bool(not failing and rep.passed and lo >= REQUIRED_LOWER),
            }
        )
        r = rows[-1]
        print(
            f"margin {m:6.3f}  T {r['motion_time_s']:.3f} s  {r['successes']}/{r['serves']}  "
            f"[{lo:.3f}, {hi:.3f}]  sweeps failing: {r['sweeps_failing'] or '-'}  "
            f"smallest sweep margin {r['min_sweep_margin']:+.3f}  "
            f"validate {'PASS' if rep.passed else 'FAIL'}",
            flush=True,
        )
    return rows


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = [100 * r["margin"] for r in rows]
    rate = [r["success_rate"] for r in rows]
    lo = [r["wilson_low"] for r in rows]
    hi = [r["wilson_high"] for r in rows]
    fig, ax = plt.subplots(figsize=(8.5, 4.5))
    ax.fill_between(m, lo, hi, alpha=0.25, label="95 % Wilson interval")
    ax.plot(m, rate, "o-", label="combined success rate")
    for r, x in zip(rows, m, strict=True):
        if r["sweeps_failing"]:
            ax.plot(x, r["success_rate"], "rx", ms=10)
    ax.plot([], [], "rx", label="a sweep fails")
    if all(r.get("min_sweep_margin") not in (None, "") for r in rows):
        ax2 = ax.twinx()
        ax2.plot(m, [float(r["min_sweep_margin"]) for r in rows], "s--", color="tab:green", ms=4)
        ax2.set_ylabel("smallest sweep margin (normalized; 0 at the tolerance)", color="tab:green")
        ax2.set_ylim(0.0, 1.0)
    ax.axhline(REQUIRED_LOWER, color="k", ls="--", lw=1, label=f"required lower bound {REQUIRED_LOWER}")
    ax.axhline(0.9, color="gray", ls=":", lw=1, label="validate's default lower bound 0.9")
    ax.set_xlabel("margin: T = (1 + margin) T*  [%]")
    ax.set_ylabel("success rate")
    ax.set_ylim(min(0.85, min(lo) - 0.01), 1.005)
    ax.set_title(f"MPC serve: margin vs success under validation's mismatch ({rows[0]['serves']} serves)")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--margins", default="0,0.005,0.01,0.015,0.02,0.025,0.03,0.04,0.05")
    ap.add_argument("--serves", type=int, default=300)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", type=Path, default=Path("runs/mpc_margin"))
    ap.add_argument("--plot-only", action="store_true", help="redraw margin.png from --out/margin.csv")
    args = ap.parse_args()
    if args.plot_only:
        with (args.out / "margin.csv").open(newline="") as f:
            read = list(csv.DictReader(f))
        keys = ("margin", "success_rate", "wilson_low", "wilson_high")
        plot([{**r, **{k: float(r[k]) for k in keys}} for r in read], args.out / "margin.png")
        return
    margins = [float(x) for x in args.margins.split(",")]
    rows = run(margins, args.serves, args.workers)
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / "margin.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot(rows, args.out / "margin.png")
    passing = [r["margin"] for r in rows if r["passes_issue11"]]
    print(f"\nwrote {args.out / 'margin.csv'} and {args.out / 'margin.png'}")
    print(
        f"smallest margin passing every sweep with Wilson lower bound >= {REQUIRED_LOWER}: "
        + (f"{min(passing):g}" if passing else "none")
    )


if __name__ == "__main__":
    main()
