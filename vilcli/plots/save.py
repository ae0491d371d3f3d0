"""Writing figures: PNG rendered in memory, then written atomically, without metadata
that would change from one matplotlib version or run to the next.

The PNG is compressed at zlib level 3 (PIL's default is 6): the files are about 8 % larger
and encoding takes about a third less time (0.14 instead of 0.21 s for the 1500 x 1339 px
model field), a tenth of what a figure costs."""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

from vilcli.artifacts.store import atomic_write_bytes

#: PIL's PNG options of every figure (see the module docstring).
PNG_OPTIONS: dict[str, Any] = {"compress_level": 3}


def save_png(fig: Any, path: str | os.PathLike[str], dpi: int) -> Path:
    """Render ``fig`` (a matplotlib Figure) to ``path`` as PNG, atomically; return the path."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None}, pil_kwargs=PNG_OPTIONS)
    out = Path(path)
    out.parent.mkdir(exist_ok=True)  # the figures folder, checked before the work began
    atomic_write_bytes(out, buf.getvalue())
    return out
