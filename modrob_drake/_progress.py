"""Progress bars for long library calls (datasets, training, evaluation)."""
from __future__ import annotations

from typing import Any


def progress_bar(iterable: Any = None, *, enabled: bool, **kwargs: Any):
    """A tqdm bar over ``iterable``: tqdm.auto's (a widget in a notebook) when ``enabled``,
    otherwise a disabled plain tqdm that prints nothing.

    tqdm.auto is imported only for a bar that is shown: importing it in a notebook without
    ipywidgets prints a warning that names the site-packages path, and a call made with
    ``progress=False`` should print nothing at all."""
    if enabled:
        from tqdm.auto import tqdm
    else:
        from tqdm import tqdm
    return tqdm(iterable, disable=not enabled, **kwargs)
