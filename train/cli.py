"""``smc-train`` entry point: parse the flags (:mod:`train.args`, whose docstring is the
``--help`` text: examples, seeds, exit status), validate them, then train or resume
(:mod:`train.runner`); ``smc-train sweep SWEEP.yml`` hands over to :mod:`train.sweep`."""

from __future__ import annotations

import dataclasses
import sys

# the flags live in train.args (imported by train.sweep too, which this module dispatches to)
from train.args import TrainArgs, _field_docs, build_parser, parse_args  # noqa: F401 - public names of smc-train's CLI


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["sweep"]:  # smc-train sweep SWEEP.yml [--backend ray] [--address ADDR]
        from train.sweep import main as sweep_main

        return sweep_main(argv[1:])
    args = parse_args(argv)
    from train import runner

    cmd = ["smc-train", *argv]
    from smc_gym.errors import SmcGymError

    try:
        from train.validate import check_args

        # before anything is built (the config is checked by runner.train)
        check_args(dataclasses.asdict(args))
        return _run(args, argv, cmd, runner)
    except SmcGymError as exc:  # a usage/config problem: say what and how to fix, no traceback
        print(f"smc-train: error: {exc}", file=sys.stderr)
        return 2


def _run(args: TrainArgs, argv: list[str], cmd: list[str], runner) -> int:
    if args.resume is not None:
        over = {k: getattr(args, k) for k in ("progress", "vec", "threads")}
        if args.timesteps is not None:
            over["timesteps"] = args.timesteps  # extend the run to a new total
        run_dir, code = runner.resume(args.resume, argv=cmd, overrides=over)
    else:
        d = dataclasses.asdict(args)
        d.pop("resume")
        run_dir, code = runner.train(d, argv=cmd)
    status = "done" if code == 0 else f"interrupted (exit {code}); continue with: smc-train --resume {run_dir}"
    print(f"smc-train: {status}; run folder {run_dir}", file=sys.stderr)
    if code == 0:
        from train.evaluation import final_lines
        from train.metadata import read_run

        for line in final_lines(read_run(run_dir)[0]):  # the last lines: trained vs base SMC, same seeds
            print(line)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
