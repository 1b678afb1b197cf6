"""``mjquad result check | recover | clean DIR``: what a result directory holds, and what a killed run left.

Every ``mjquad run --out DIR`` streams into a hidden sibling ``.DIR.<id>.tmp`` (packed into
``trajectory.npz`` at the save unless ``--stream``): its ``scenario.toml`` and ``partial.json``
(which run, whose process) before the first tick, then its samples at least once a second
(:mod:`mjquad.sim.recorder`). Killed, that folder stays: ``check``
finds it and says where its samples stop, ``mjquad run --resume DIR`` finishes it from its last
checkpoint (the loop's whole state, every minute of wall time by default), ``recover`` saves those samples as DIR (status
``interrupted``; plots and renders work on it), ``clean`` removes what no live run is writing.
A save killed just before its rename into place leaves the whole result there instead: ``check``
names it, ``clean`` keeps it, ``recover`` and ``--resume`` rename it into place.
Exit codes of ``check``: 0 a finished result (or a run still writing), 1 only what a killed run
left, 2 nothing of an mjquad result at DIR.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path

from mjquad.core.errors import ConfigError


def register(sub) -> None:
    p = sub.add_parser("result", help="check a result directory, or recover / clean what a killed run left",
                       description=__doc__.split("\n\n")[1], formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n  mjquad result check runs/soak\n  mjquad result recover runs/soak\n"
                              "  mjquad result clean runs/soak")
    p.add_argument("action", choices=("check", "recover", "clean"))
    p.add_argument("dir", help="the result directory (the --out of the run)")
    p.set_defaults(func=_main)


def leftovers(out: Path) -> list[Path]:
    """Hidden siblings ``.NAME.*.tmp`` of ``out`` (a streaming run's folder, or an unfinished save)."""
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        return []
    return sorted((p for p in parent.glob(f".{out.name}.*.tmp") if p.is_dir()), key=lambda p: p.stat().st_mtime)


def finish_save(out: Path) -> Path | None:
    """The newest whole result a save killed before its rename left beside ``out``, renamed into
    place (``out`` free); the folder it was in, or None where there is none."""
    from mjquad.core.result import unrenamed_save

    saves = [p for p in leftovers(out) if unrenamed_save(p)]
    if not saves or os.path.lexists(out):
        return None
    os.replace(saves[-1], out)
    return saves[-1]


def _size(p: Path) -> int:
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file())


def describe(p: Path) -> tuple[str, bool | None]:
    """One line on a leftover folder, and whether its writer is alive."""
    from mjquad.core.result import CHECKPOINT, PARTIAL, Result, unrenamed_save, writer_alive

    mb = f"{_size(p) / 2**20:.1f} MB"
    if unrenamed_save(p):  # kept by clean: the run's whole result
        return (f"{p.name}: a whole saved result, its save killed before the rename into place ({mb}); "
                "'mjquad result recover' or 'mjquad run --resume' moves it there"), None
    if not (p / PARTIAL).is_file():
        return f"{p.name}: an unfinished save or an older run's folder ({mb}), no readable samples", False
    try:
        info = json.loads((p / PARTIAL).read_text())
    except (OSError, ValueError) as exc:
        return f"{p.name}: its {PARTIAL} is unreadable ({' '.join(str(exc).split())[:200]}) ({mb})", False
    alive = writer_alive(info)
    try:
        r = Result.load(p)
        n, last = len(r.times), (f"t = {float(r.times[-1]):g} s" if len(r.times) else "no sample yet")
    except (ConfigError, OSError, ValueError, EOFError) as exc:
        return f"{p.name}: unreadable ({' '.join(str(exc).split())[:200]})", alive
    who = {True: f"still running (pid {info['pid']})", False: f"killed (pid {info['pid']} is gone)",
           None: f"written by pid {info.get('pid')} on {info.get('host')}"}[alive]
    mark = " with a checkpoint" if (p / CHECKPOINT).is_file() else ""
    return (f"{p.name}: {info.get('scenario')} {who}; {n} samples up to {last} of {info.get('duration'):g} s ({mb})"
            f"{mark}", alive)


def _main(args) -> int:
    from mjquad.core.result import Result, is_result_dir

    out = Path(args.dir)
    left = leftovers(out)
    finished = is_result_dir(out)
    if args.action == "check":
        lines = []
        if finished:
            r = Result.load(out)
            lines.append(f"{out}: a saved result, status {r.status}, {len(r.times)} samples up to "
                         f"t = {float(r.times[-1]):g} s" if len(r.times) else f"{out}: a saved result with no samples")
        notes = [describe(p) for p in left]
        lines += [f"  left beside it: {text}" for text, _ in notes]
        if not finished and not left:
            raise ConfigError(f"{out}: no saved result there and nothing a run left beside it (.{out.name}.*.tmp)")
        dead = [p for p, (_, alive) in zip(left, notes) if alive is False]
        if dead:
            lines.append(f"  'mjquad run --resume {out}' finishes the newest killed run (from its last checkpoint, "
                         f"to the uninterrupted run's result); 'mjquad result recover {out}' saves its samples "
                         f"as they are; 'mjquad result clean {out}' removes what killed runs left")
        print("\n".join(lines))
        return 0 if finished or any(alive for _, alive in notes) else 1
    if args.action == "recover":
        from mjquad.core.result import PARTIAL

        if finished:  # the run was saved whole; whatever is beside it is for `clean`
            raise ConfigError(f"{out}: already a saved result, nothing to recover (mjquad result clean {out} "
                              f"removes what a killed run left beside it)")
        saved = finish_save(out)
        if saved is not None:
            print(f"{out}: moved into place, the whole result a killed save left in {saved.name}")
            return 0
        dead = [p for p in left if (p / PARTIAL).is_file() and describe(p)[1] is False]
        if not dead:
            raise ConfigError(f"{out}: nothing a killed run left beside it to recover (mjquad result check {out})")
        src = dead[-1]
        r = Result.load(src)
        saved = r.save(out)  # refuses an occupied DIR; the folder is renamed into place
        print(f"{saved}: recovered {len(r.times)} samples ({r.reason})")
        return 0
    gone = 0
    for p in left:
        text, alive = describe(p)
        if alive is False:
            size = _size(p)
            shutil.rmtree(p)
            gone += size
            print(f"removed {text}")
        else:
            print(f"kept {text}")
    if not left:
        print(f"{out}: nothing left beside it")
    elif gone:
        print(f"{gone / 2**20:.1f} MB freed")
    return 0
