"""Bad input, damaged files and a large label file (issue 10).

Rows:

* the corpus of ``tests/test_bad_input.py`` run in-process through
  ``cli.main``: how many cases, how many ended other than "exit 2, one line,
  no traceback, nothing changed", and the median / slowest refusal; the
  reference is ``vsprite --version`` (argparse alone) in the same process;
* the corpus's subprocess sample: segfaults (negative exit codes);
* a labelling POST with a 1-million-line ``labels.jsonl``: append + read of
  the in-memory replay, against parsing the file afresh (what every POST did
  before, 12–13 s on the issue's machine).
"""
from __future__ import annotations

import contextlib
import io
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ._harness import ROOT, median_time, row

STAGE = "hostile"


def _corpus_module():
    sys.path[:0] = [str(ROOT / "tests"), str(ROOT / "src")]
    import test_bad_input  # noqa: E402  (the corpus lives with the tests)

    return test_bad_input


def _run_case(mod, case, project: Path, busy: int) -> tuple[bool, float, str]:
    """(refused cleanly and changed nothing, seconds, first stderr line)."""
    import hostile
    from videosprites.cli import main

    with tempfile.TemporaryDirectory() as tmp, contextlib.chdir(tmp):
        t = Path(tmp)
        if case.setup:
            case.setup(t)
        before_p, before_t = hostile.snapshot(project), hostile.snapshot(t)
        err = io.StringIO()
        t0 = time.perf_counter()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main(mod._argv(case, project, t, busy))
            except SystemExit as exc:
                rc = exc.code
            except Exception as exc:  # a traceback: counted, not raised
                rc, err = -1, io.StringIO(f"Traceback: {type(exc).__name__}: {exc}")
        took = time.perf_counter() - t0
        lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
        ok = (rc == 2 and len(lines) == 1 and "Traceback" not in err.getvalue()
              and hostile.snapshot(project) == before_p and hostile.snapshot(t) == before_t)
        return ok, took, lines[0] if lines else ""


def corpus_rows(quick: bool) -> list[dict]:
    import socket

    mod = _corpus_module()
    import hostile
    cases = mod.CASES[::7] if quick else mod.CASES
    project = hostile.project_copy(Path(tempfile.mkdtemp()) / "P")
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    results = [_run_case(mod, c, project, busy.getsockname()[1]) for c in cases]
    busy.close()
    bad = [c.id for c, (ok, _, _) in zip(cases, results) if not ok]
    times = [t for _, t, _ in results]
    from videosprites.cli import main

    def version():
        with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
            main(["--version"])
    ref, _ = median_time(version, repeat=5)
    rows = [row(STAGE, f"bad-input corpus: {len(cases)} command lines (tests/test_bad_input.py)",
                f"{len(cases) - len(bad)} refused cleanly, {len(bad)} not; median {statistics.median(times) * 1e3:.0f} ms, "
                f"slowest {max(times):.2f} s", f"--version {ref * 1e3:.1f} ms",
                f"{statistics.median(times) / ref:.0f}x",
                notes="clean = exit 2, one stderr line, no traceback, project and -o target unchanged"
                      + (f"; not clean: {', '.join(bad[:5])}" if bad else ""))]
    sample = mod.SUBPROCESS_SAMPLE
    codes = []
    for case in sample:
        with tempfile.TemporaryDirectory() as tmp:
            if case.setup:
                case.setup(Path(tmp))
            proc = subprocess.run([sys.executable, "-m", "videosprites", *mod._argv(case, project, Path(tmp), 1)],
                                  capture_output=True, text=True, cwd=tmp,
                                  env={"PYTHONPATH": str(ROOT / "src"), "PATH": "/usr/bin:/bin"})
            codes.append(proc.returncode)
    rows.append(row(STAGE, f"corpus sample in real processes ({len(sample)} damaged-file and output cases)",
                    f"exit codes {sorted(set(codes))}; {sum(c < 0 for c in codes)} segfaults",
                    notes="a negative exit code would be a signal (−11 = segfault)"))
    return rows


def labels_rows(quick: bool) -> list[dict]:
    from videosprites.similarity.labelstore import LabelStore

    m = 100_000 if quick else 1_000_000
    folder = Path(tempfile.mkdtemp())
    path = folder / "labels.jsonl"
    rng = np.random.default_rng(0)
    i, j = rng.integers(0, 5000, m), rng.integers(0, 5000, m)
    with open(path, "w") as f:
        f.writelines(json.dumps({"i": int(a), "j": int(b), "label": int(k % 2), "source": "estimate",
                                 "time": 1.0}) + "\n" for k, (a, b) in enumerate(zip(i, j)))
    store = LabelStore(path, n=5000)
    store.read()
    counter = iter(range(10 ** 6))

    def post():
        store.append(int(next(counter)) % 4999, 7, 1, "human")
        store.read()
    ours, _ = median_time(post, repeat=5)
    ref, _ = median_time(lambda: LabelStore(path, n=5000).read(), repeat=1)
    return [row(STAGE, f"a labelling POST with {m:,} lines in labels.jsonl (append + replay)",
                f"{ours * 1e3:.0f} ms", f"fresh parse {ref:.1f} s", f"{ref / ours:.0f}x faster",
                notes="the replay is kept in memory as numpy columns and extended by the store's own appends")]


def run(quick: bool = False) -> list[dict]:
    return corpus_rows(quick) + labels_rows(quick)
