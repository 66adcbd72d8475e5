"""Execute the analyses notebooks in place, so that they are committed with their outputs.

    python analyses/execute.py            # the committed outputs (data sizes: each notebook's header)
    python analyses/execute.py --full     # on the full data (the commands in each header)
    python analyses/execute.py table3_ik  # only some notebooks

Each notebook runs in a fresh kernel with ``analyses/`` as its working
directory and is written back whole; ``--full`` sets ``MODROB_FULL=1``, which
the notebooks' parameter cells read. A notebook whose file would exceed
``--max-mb`` (default 1 MB) is not written (exit 1). The test suite executes
copies at a tiny size instead (``tests/test_notebooks.py``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def execute(path: Path, *, full: bool, timeout: float, max_mb: float) -> tuple[int, float]:
    """Run ``path`` top to bottom and write it back; ``(bytes written, seconds)``."""
    import nbclient
    import nbformat

    os.environ.pop("MODROB_TINY", None)
    if full:
        os.environ["MODROB_FULL"] = "1"
    else:
        os.environ.pop("MODROB_FULL", None)
    # The kernel's inline backend, so that figures are kept as images in the outputs.
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"
    nb = nbformat.read(str(path), as_version=4)
    t0 = time.perf_counter()
    nbclient.NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent)}}).execute()
    seconds = time.perf_counter() - t0
    text = nbformat.writes(nb) + "\n"
    size = len(text.encode("utf-8"))
    if size > max_mb * 1e6:
        raise SystemExit(f"analyses/execute.py: error: {path.name} would be {size / 1e6:.2f} MB "
                         f"(> {max_mb} MB); not written")
    tmp = path.with_suffix(".ipynb.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return size, seconds


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("notebooks", nargs="*", help="notebook stems (default: all)")
    ap.add_argument("--full", action="store_true", help="the full data (MODROB_FULL=1)")
    ap.add_argument("--timeout", type=float, default=4 * 3600, help="per cell [s]")
    ap.add_argument("--max-mb", type=float, default=1.0)
    args = ap.parse_args(argv)
    paths = sorted(HERE.glob("*.ipynb"))
    if args.notebooks:
        wanted = {Path(n).stem for n in args.notebooks}
        unknown = wanted - {p.stem for p in paths}
        if unknown:
            ap.error(f"no such notebook: {', '.join(sorted(unknown))}")
        paths = [p for p in paths if p.stem in wanted]
    for p in paths:
        size, seconds = execute(p, full=args.full, timeout=args.timeout, max_mb=args.max_mb)
        print(f"{p.name}: executed in {seconds:.0f} s, {size / 1e3:.0f} kB", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
