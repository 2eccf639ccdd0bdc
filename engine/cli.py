"""``python -m engine``: the command-line interface over the engine's Python API.

Exit codes: 0 done, 2 bad input (one line per problem on stderr), 1 internal error,
130 interrupted (Ctrl-C, SIGTERM or a cancelled job).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import traceback

from . import __version__, rigs
from .errors import BadInput, Interrupted
from .pipeline import validation_path
from .progress import Progress
from .rigs.contract import SIZES

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--progress",
        choices=("auto", "bar", "json", "none"),
        default="auto",
        help="progress display: a bar on a terminal (auto), JSON lines on stdout (json, what "
        "the Blender add-on reads), or nothing",
    )
    p.add_argument(
        "--variant",
        default=None,
        help="Mitsuba variant: auto, llvm, scalar, cuda or a full name such as scalar_rgb "
        "(default: $ACQLAB_MITSUBA_VARIANT or auto)",
    )
    p.add_argument("--threads", type=int, default=None, help="worker threads (default: all cores)")


def _add_size(p: argparse.ArgumentParser, default: str | None = None) -> None:
    p.add_argument(
        "--size",
        choices=SIZES,
        default=default,
        help="run the rig at the size the tests (test), the demo (demo) or the scene file "
        f"itself (full) use (default: {default or 'as the file says, i.e. full'})",
    )


def _add_workers(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="render frames on N local worker processes (Dask; default 1: in this process)",
    )
    p.add_argument(
        "--dask-scheduler",
        default=None,
        metavar="ADDRESS",
        help="render frames on the workers of a running Dask scheduler, e.g. tcp://lab-pc:8786 "
        "(the capture folder must be on a filesystem they share; docs/workers.md)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m engine",
        description="Acquisition Lab engine: simulate captures of acquisition rigs with Mitsuba, "
        "fit their models, validate them against ground truth and write reports.",
    )
    parser.add_argument("--version", action="version", version=f"acquisition_lab {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")

    p = sub.add_parser("doctor", help="check Python, bpy, Mitsuba variants, LLVM, caches, threads")
    p.add_argument("--json", action="store_true", help="print the findings as JSON")
    p.add_argument("--no-cache", action="store_true", help="probe the variants again")

    p = sub.add_parser("simulate", help="simulate a capture of a rig scene file")
    p.add_argument("rig", help="rig scene file (TOML)")
    p.add_argument("--out", required=True, help="capture folder (created, or resumed)")
    _add_size(p)
    _add_common(p)
    _add_workers(p)

    p = sub.add_parser("fit", help="fit the model of a capture folder")
    p.add_argument("capture", help="capture folder (with capture.json)")
    p.add_argument("--out", required=True, help="model folder to write")
    p.add_argument(
        "--rig",
        default=None,
        help="the capture's rig file with other fitting settings (slanted edge: [analysis]); "
        "default: the settings stored in the capture",
    )
    _add_common(p)

    p = sub.add_parser("validate", help="compare a model with the independent truth of its capture")
    p.add_argument("capture", help="capture folder (with capture.json)")
    p.add_argument("model", help="model folder (with model.json) fitted from it")
    _add_common(p)

    p = sub.add_parser("run", help="simulate, fit, validate and report a rig scene file")
    p.add_argument("rig", help="rig scene file (TOML)")
    p.add_argument(
        "--out", required=True, help="output folder (rig.toml, capture/, model/, report/)"
    )
    _add_size(p)
    _add_common(p)
    _add_workers(p)

    p = sub.add_parser("demo", help="run the embedded scenes and write a report")
    p.add_argument("--out", default="demo-out", help="output folder (default: demo-out)")
    p.add_argument("--full", action="store_true", help="run every scene at full size")
    p.add_argument("scenes", nargs="*", help="scene files (default: every scenes/*.toml)")
    _add_size(p, None)
    _add_common(p)
    _add_workers(p)

    p = sub.add_parser("check-rig", help="validate a rig scene file and print it normalised")
    p.add_argument("rig", help="rig scene file (TOML)")

    for kind, verb in rigs.all_verbs():
        p = sub.add_parser(
            verb.name, help=f"{verb.help} [{kind}]", description=verb.description or verb.help
        )
        verb.add_arguments(p)
        p.set_defaults(rig_verb=verb)
    return parser


def _json_channel():
    """A private copy of stdout for the JSON-line events; fd 1 then points at stderr.

    Native libraries (Dr.Jit, Mitsuba) may write to fd 1 themselves, e.g. while a kernel is
    interrupted; on the event stream that would corrupt the very lines the Blender add-on and
    scripts parse. With the events on their own descriptor, stray output lands on stderr.
    """
    sys.stdout.flush()
    fd = os.dup(1)
    os.dup2(2, 1)
    return os.fdopen(fd, "w", buffering=1, encoding="utf-8")


def _progress(args: argparse.Namespace) -> Progress:
    mode = getattr(args, "progress", "none") or "none"
    if mode == "json":
        return Progress("json", stream=_json_channel())
    return Progress(mode)


def _set_threads(args: argparse.Namespace) -> None:
    threads = getattr(args, "threads", None)
    if threads is not None:
        if threads < 1:
            raise BadInput(f"--threads = {threads}: expected an integer >= 1")
        os.environ["ACQLAB_THREADS"] = str(threads)


def _frame_options(args: argparse.Namespace, progress: Progress) -> dict:
    """The options of the verbs that simulate: progress, variant, size and where frames run."""
    return {
        "progress": progress,
        "variant": args.variant,
        "size": args.size,
        "workers": args.workers,
        "dask_scheduler": args.dask_scheduler,
    }


def _dispatch(args: argparse.Namespace, progress: Progress) -> int:
    from . import api

    verb = args.verb
    if verb == "doctor":
        from .doctor import doctor, format_report

        report = doctor(use_cache=not args.no_cache)
        print(json.dumps(report, indent=2) if args.json else format_report(report))
        return EXIT_OK
    if verb == "check-rig":
        from .rigfile import dumps_rig, load_rig

        sys.stdout.write(dumps_rig(load_rig(args.rig)))
        return EXIT_OK
    _set_threads(args)
    if verb == "simulate":
        progress.start("simulate", rig=args.rig)
        out = api.simulate(args.rig, args.out, **_frame_options(args, progress))
        result = {"capture": str(out)}
    elif verb == "fit":
        progress.start("fit", capture=args.capture)
        out = api.fit(args.capture, args.out, progress=progress, rig=args.rig)
        result = {"model": str(out)}
    elif verb == "validate":
        progress.start("validate", capture=args.capture, model=args.model)
        figures = api.validate(args.capture, args.model, progress=progress)
        result = {"validation": str(validation_path(args.model)), "figures": figures}
    elif verb == "run":
        progress.start("run", rig=args.rig)
        result = api.run(args.rig, args.out, **_frame_options(args, progress))
    elif verb == "demo":
        progress.start("demo", out=args.out)
        if args.full and args.size not in (None, "full"):
            raise BadInput(f"--full and --size {args.size}: give one of them")
        index = api.demo(
            args.out, full=args.full, scenes=args.scenes or None, **_frame_options(args, progress)
        )
        result = {"report": str(index)}
    else:
        return args.rig_verb.run(args, progress)
    progress.done(result)
    if progress.mode != "json":
        for key in ("report", "capture", "model"):
            if key in result:
                print(f"{key}: {result[key]}")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.verb is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    progress = _progress(args)

    def on_signal(signum, frame):
        # SIGTERM (Blender's Cancel) or Ctrl-C: stop cleanly at the next check, between sweep
        # positions, rather than raising inside Mitsuba's kernels. A second one stops at once.
        if progress.cancelled:
            raise KeyboardInterrupt
        progress.cancel()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        return _dispatch(args, progress)
    except BadInput as exc:
        for line in exc.problems:
            print(f"error: {line}", file=sys.stderr)
        progress.error(EXIT_BAD_INPUT, "; ".join(exc.problems))
        return EXIT_BAD_INPUT
    except (Interrupted, KeyboardInterrupt):
        print(
            "interrupted: finished frames are kept; run the same command again to resume",
            file=sys.stderr,
        )
        progress.error(EXIT_INTERRUPTED, "interrupted")
        return EXIT_INTERRUPTED
    except Exception as exc:  # an internal error: say so plainly, with the traceback
        if _caused_by_interrupt(exc):
            print(
                "interrupted: finished frames are kept; run the same command again to resume",
                file=sys.stderr,
            )
            progress.error(EXIT_INTERRUPTED, "interrupted")
            return EXIT_INTERRUPTED
        traceback.print_exc()
        print(f"internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        progress.error(EXIT_INTERNAL, f"{type(exc).__name__}: {exc}")
        return EXIT_INTERNAL
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _caused_by_interrupt(exc: BaseException) -> bool:
    """An interrupt raised inside a native call may come back wrapped (e.g. by drjit.custom)."""
    seen = 0
    while exc is not None and seen < 20:
        if isinstance(exc, (KeyboardInterrupt, Interrupted)):
            return True
        exc = exc.__cause__ or exc.__context__
        seen += 1
    return False


def entry() -> None:
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    entry()


__all__ = ["main", "build_parser"]
