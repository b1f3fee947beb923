# SPDX-License-Identifier: GPL-3.0-or-later
"""The ``tqlbo`` command line (console script ``tqlbo = tqlbo.cli:main``).

``tqlbo batch TOOL INPUT... --out DIR [options] [tool parameters]`` — see docs/batch.md and
``tqlbo batch --help``. Exit status: 0 every input succeeded (or was up to date), 1 some input
failed (the report says which), 2 usage error, 130 interrupted (Ctrl-C).

Tool parameters are the Python API's keyword arguments with the same names
(``--lambda_factor 0.5``); booleans as ``--use_volume_preserve`` / ``--no-use_volume_preserve``.
"""

from __future__ import annotations

import argparse
import sys

EXAMPLES = """\
examples:
  tqlbo batch smooth scans/ --out smoothed/ --lambda_factor 0.5 --iterations 3
  tqlbo batch enhance 'assets/**/*.obj' --out enhanced/ --lambda_factor -30 --workers 2
  tqlbo batch family spot.obj --out fam/ --lambda_end -240 --steps 48
  tqlbo batch skeleton models/*.ply --out skel/ --scheduler tcp://10.0.0.5:8786
  tqlbo batch check library/ --out checks/ --quiet
  tqlbo batch smooth shots/ --blend --objects 'Char*' --out shots_smoothed/

exit status: 0 all inputs ok or up to date, 1 some input failed (see the report), 2 usage error,
130 interrupted. The report is OUT/tqlbo-report.csv and .json unless --report says otherwise.
"""

TOOL_HELP = {
    "smooth": "tqlbo.smooth (λ > 0 smooths)",
    "enhance": "tqlbo.smooth with the Enhance defaults (λ = -30: inflate along the curvature)",
    "family": "one output mesh per λ from lambda_start to lambda_end (a tqlbo.Smoother shared by all)",
    "skeleton": "tqlbo.skeleton: graph as JSON + polyline OBJ",
    "check": "assemble every Laplacian kind and check its invariants (JSON per input)",
}


PARAM_HELP = {
    "lambda_factor": "signed diffusion factor λ: > 0 smooths, < 0 inflates / enhances",
    "lambda_border": "signed factor for boundary vertices (0 keeps them fixed)",
    "iterations": "implicit steps",
    "use_volume_preserve": "rescale to the initial enclosed volume after each step",
    "use_normalized": "normalized operator D⁻¹C (scale-independent λ) or M⁻¹C",
    "use_x": "write x", "use_y": "write y", "use_z": "write z",
    "laplacian": "operator kind",
    "update_curvature": "rebuild the operator at every iteration",
    "solver": "sparse Cholesky, conjugate gradients, or chosen by cost",
    "mass": "mass of the area-weighted operator",
    "lambda_start": "λ of the first member", "lambda_end": "λ of the last member",
    "steps": "equal λ steps (steps + 1 members)",
    "wl0": "initial contraction weight (default: 1e-3 × faces)", "sl": "growth of W_L per iteration",
    "wh0": "initial attraction weight", "wl_max": "cap of W_L", "wh_max": "cap of W_H",
    "wd": "plane constraint relative to W_H (0: off)", "volume_ratio": "stop at this volume ratio",
    "max_iterations": "contraction iterations at most", "row_cap": "Laplacian row rescale threshold",
    "shape_weight": "surgery shape cost weight", "sampling_weight": "surgery sampling cost weight",
    "refine": "move nodes to their regions' centres", "prune": "merge twigs shorter than the local radius",
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.print_usage(sys.stderr)
        self.exit(2, f"tqlbo: error: {message}\n")


def build_parser():
    from .batch.io import FORMATS
    from .batch.jobs import TOOLS

    p = _Parser(prog="tqlbo", description="Laplacian mesh processing for triangle, quad and polygon meshes "
                "(TQLBO).", formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXAMPLES)
    p.add_argument("--version", action="store_true", help="print the tqlbo version and exit")
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    batch = sub.add_parser("batch", help="run a tool on many mesh or .blend files",
                           formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXAMPLES,
                           description="Run a tool on every input: files, folders (walked recursively) or "
                           "glob patterns. Outputs go to --out, never over an input.")
    tools = batch.add_subparsers(dest="tool", metavar="TOOL", parser_class=_Parser, required=True)
    for name, spec in TOOLS.items():
        t = tools.add_parser(name, help=TOOL_HELP[name], description=TOOL_HELP[name],
                             formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EXAMPLES)
        t.add_argument("inputs", nargs="+", metavar="INPUT", help="mesh files, folders or glob patterns")
        g = t.add_argument_group("batch options")
        g.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
        g.add_argument("--workers", type=int, default=None, metavar="N",
                       help="local worker processes (default: the machine's cores); threads per worker = cores // N")
        g.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask cluster, e.g. tcp://HOST:8786")
        g.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                       help="seconds to wait for the Dask scheduler (default 10)")
        g.add_argument("--threads", type=int, default=None, metavar="T",
                       help="solver threads per job on Dask workers (RAYON_NUM_THREADS; default: the worker's)")
        g.add_argument("--format", choices=FORMATS, default=None, help="output mesh format (default: the input's)")
        g.add_argument("--force", action="store_true", help="redo inputs whose recorded output matches")
        g.add_argument("--report", metavar="STEM", help="report path without extension (default OUT/tqlbo-report)")
        g.add_argument("--quiet", "-q", action="store_true", help="no progress bar, no per-input lines")
        g.add_argument("--verbose", "-v", action="store_true", help="one line per input")
        g.add_argument("--blend", action="store_true", help="inputs are .blend files (needs the bpy module)")
        g.add_argument("--objects", metavar="PATTERN", default="*",
                       help="with --blend: mesh objects whose names match this fnmatch pattern (default *)")
        g.add_argument("--base-mesh", dest="base_mesh", action="store_true",
                       help="with --blend: process each mesh's own data and keep the modifiers (TQ stacks included) "
                       "instead of the objects as Blender evaluates and renders them (the default)")
        if name in ("smooth", "enhance", "family"):
            g.add_argument("--vertex_group", metavar="NAME", default=None,
                           help="with --blend: per-vertex weights from this vertex group of each object, 0 outside "
                           "it (!NAME inverts)")
        if spec:
            tp = t.add_argument_group(f"{name} parameters (the Python API's names)")
            for key, (typ, default, *choices) in spec.items():
                what = PARAM_HELP.get(key, "")
                if typ is bool:
                    tp.add_argument(f"--{key}", dest=key, action=argparse.BooleanOptionalAction, default=None,
                                    help=f"{what} (default {'on' if default else 'off'})".strip())
                else:
                    tp.add_argument(f"--{key}", dest=key, type=typ, default=None, choices=choices[0] if choices else None,
                                    metavar=None if choices else typ.__name__.upper(),
                                    help=f"{what} (default {default})".strip())
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    if args.version:
        import tqlbo

        print(tqlbo.__version__)
        return 0
    if args.command != "batch":
        build_parser().print_help(sys.stderr)
        return 2
    return _batch(args)


def _batch(args):
    from .batch import TOOLS, OutputFolderError, run_batch
    from .batch.report import Progress, summary
    from .batch.runner import SchedulerError, is_tty

    def usage(msg):
        print(f"tqlbo: error: {msg}", file=sys.stderr)
        return 2

    if args.workers is not None and args.workers < 1:
        return usage(f"--workers must be at least 1, got {args.workers}")
    if args.threads is not None and args.threads < 1:
        return usage(f"--threads must be at least 1, got {args.threads}")
    if args.scheduler is not None and args.workers is not None:
        return usage("--workers is for local runs; with --scheduler the cluster's workers are used")
    if args.blend and args.tool not in ("smooth", "enhance", "family", "check"):
        return usage(f"--blend supports smooth, enhance, family and check, not {args.tool} (use the add-on)")
    if getattr(args, "vertex_group", None) and not args.blend:
        return usage("--vertex_group needs --blend (mesh files have no vertex groups)")
    if args.base_mesh and not args.blend:
        return usage("--base-mesh needs --blend")
    if args.blend and args.format:
        return usage("--format is for mesh files; .blend files are saved as .blend")
    params = {k: getattr(args, k) for k in TOOLS[args.tool] if getattr(args, k) is not None}
    from .batch.plan import expand_inputs

    found, missing = expand_inputs(args.inputs, blend=args.blend)
    progress = Progress(len(found), bar=is_tty(), quiet=args.quiet, verbose=args.verbose)
    try:
        result = run_batch(args.tool, args.inputs, args.out, params, workers=args.workers, scheduler=args.scheduler,
                           fmt=args.format, force=args.force, blend=args.blend, objects=args.objects,
                           base_mesh=args.base_mesh, vertex_group=getattr(args, "vertex_group", None),
                           report=args.report, threads=args.threads, progress=progress,
                           connect_timeout=args.connect_timeout)
    except SchedulerError as ex:
        progress.close()
        print(f"tqlbo: error: {ex}", file=sys.stderr)
        return 1
    except OutputFolderError as ex:
        progress.close()
        print(f"tqlbo: error: {ex}", file=sys.stderr)
        return 1
    except ValueError as ex:  # parameter validation before any job
        progress.close()
        return usage(str(ex))
    for rec in result.records:
        if rec["status"] not in ("ok", "skipped") and rec["input"] in {m[0] for m in missing}:
            print(f"{rec['status']:>11}  {rec['message']}", file=sys.stderr)
    tail = " (interrupted)" if result.interrupted else ""
    if not args.quiet or result.exit_code:
        print(f"tqlbo batch {args.tool}: {summary(result.records)}{tail}; report {result.report_paths[0]}",
              file=sys.stderr)
    return result.exit_code


if __name__ == "__main__":
    sys.exit(main())
