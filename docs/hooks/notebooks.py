"""MkDocs hook: the notebooks of ``notebooks/`` as pages of the site, under ``notebooks/``.

The notebooks stay where they are (``pytest`` runs them there through nbmake, and their
committed copies hold the outputs of a full run); this hook adds each ``notebooks/*.ipynb``
to the site's files before mkdocs-jupyter looks at them, so that the plugin renders it with
its committed outputs (``execute: false`` in ``mkdocs.yml``). No copy or symlink lives under
``docs/``, so the rendered page can never be an old copy.
"""

from __future__ import annotations

from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, Files

#: The folder that holds the notebooks, relative to ``mkdocs.yml``.
NOTEBOOKS = "notebooks"


@event_priority(100)  # before mkdocs-jupyter's on_files (priority 0) wraps the notebook files
def on_files(files: Files, config) -> Files:
    root = Path(config.config_file_path).resolve().parent
    for path in sorted((root / NOTEBOOKS).glob("*.ipynb")):
        uri = f"{NOTEBOOKS}/{path.name}"
        if files.get_file_from_path(uri) is None:
            files.append(File(uri, src_dir=str(root), dest_dir=config.site_dir,
                              use_directory_urls=config.use_directory_urls))
    return files
