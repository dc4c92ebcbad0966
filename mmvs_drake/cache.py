"""The toolkit's cache folder, outside the package: converted meshes, tag textures, checks.

``MMVS_CACHE_DIR`` when set, else the user's cache folder (platformdirs, e.g.
``~/.cache/mmvs_drake`` on Linux). Everything in it can be deleted: it is made again.
"""

from __future__ import annotations

import os
from pathlib import Path

import platformdirs


def cache_dir(kind: str) -> Path:
    """The cache's sub-folder ``kind`` (``meshes``, ``tags``, ``check``); not created here."""
    root = os.environ.get("MMVS_CACHE_DIR")
    return (Path(root) if root else Path(platformdirs.user_cache_dir("mmvs_drake"))) / kind
