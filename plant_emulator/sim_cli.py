"""seat-sim: offline simulations (the paper's case; closed-loop runs, sweeps and tuning)."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from firmware_py.core.errors import UsageError
from firmware_py.runtime.command import (
    CommandParser,
    add_common_options,
    prepare_output_dir,
    run_command,
    write_atomic,
)
from plant_emulator import closed_loop_cli
from plant_emulator.study.cli import add_tune_command


def _add_paper(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "paper",
        help="reproduce the paper's sections 8-9 (SMC against SMC+QFT), Fig. 3-12 and metrics",
        description="Reproduce sections 8 and 9 of the paper with its own values: SMC with sgn(s) "
        "(section 8) and SMC with the time-varying boundary layer (section 9) on the "
        "force-level seat model, 1 kHz control, 10 RK4 substeps per period. Writes "
        "fig03..fig12 PNGs and metrics.json into --out and prints the metrics table.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", type=Path, required=True, help="output directory (created)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    p.add_argument("--mass", type=float, default=70.0, help="true driver+seat mass m_h [kg]")
    p.add_argument("--mass-min", type=float, default=50.0, help="mass lower bound [kg]")
    p.add_argument("--mass-max", type=float, default=100.0, help="mass upper bound [kg]")
    p.add_argument("--xs-bound", type=float, default=0.3,
                   help="sprung-mass position bound |x_s| <= this [m]")
    p.add_argument("--spring", type=float, default=100.0, help="seat spring k_h [N/m]")
    p.add_argument("--lambda", dest="lambda_", type=float, default=20.0,
                   help="surface bandwidth lambda (eq. 8) [1/s]")
    p.add_argument("--eta", type=float, default=0.1, help="reaching margin eta (eq. 11) [m/s^2]")
    p.add_argument("--alpha", type=float, default=0.0,
                   help="exponential reaching rate alpha (section 5) [1/s]")
    p.add_argument("--phi0", type=float, default=0.1, help="initial boundary layer phi(0) [m/s]")
    p.add_argument("--x0", type=float, default=0.1, help="initial seat position [m]")
    p.add_argument("--v0", type=float, default=1.0, help="initial seat velocity [m/s]")
    p.add_argument("--sprung-estimate", choices=("paper", "midpoint"), default="paper",
                   help="x_ses rule: the paper's sqrt(|min*max|) or the interval midpoint")
    p.add_argument("--no-figures", action="store_true", help="write metrics only")
    p.set_defaults(func=_cmd_paper)


def _cmd_paper(args: argparse.Namespace) -> int:
    from firmware_py.core.smc import MassBounds, SlidingGains
    from plant_emulator.paper import PaperCase, markdown_table, run_paper
    from plant_emulator.physics.seat import SeatParams

    settle_s = 1.0  # the metrics are judged over t >= 1 s (plant_emulator.paper.metrics)
    if not args.duration > settle_s:
        raise UsageError(f"--duration: must be > {settle_s:g} s (the metrics are judged after "
                         f"the first second), got {args.duration:g}")
    out = prepare_output_dir(args.out, "--out")  # before the run, not after it
    case = PaperCase(
        seat=SeatParams(mass_kg=args.mass, spring_n_per_m=args.spring),
        masses=MassBounds(args.mass_min, args.mass_max),
        sprung_position_bound_m=args.xs_bound,
        gains=SlidingGains(args.lambda_, args.eta, args.alpha),
        phi_initial=args.phi0,
        initial_position_m=args.x0,
        initial_velocity_mps=args.v0,
        duration_s=args.duration,
        sprung_estimate_rule=args.sprung_estimate,
    )
    started = time.perf_counter()
    traces, results = run_paper(case)
    write_atomic(out / "metrics.json", json.dumps(results, indent=2) + "\n")
    figures = []
    if not args.no_figures:
        from plant_emulator.paper_figures import write_figures

        figures = write_figures(traces, args.out)
    print(markdown_table(results))
    print(f"\nwrote {args.out / 'metrics.json'} and {len(figures)} figures "
          f"in {time.perf_counter() - started:.1f} s")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = CommandParser(prog="seat-sim", description=__doc__)
    add_common_options(parser)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_paper(sub)
    closed_loop_cli.add_commands(sub)
    add_tune_command(sub)
    for subparser in sub.choices.values():
        add_common_options(subparser, is_subcommand=True)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run_command("seat-sim", build_parser, lambda args: int(args.func(args)), argv)


if __name__ == "__main__":
    sys.exit(main())
