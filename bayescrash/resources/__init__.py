"""Package data: the bundled study files and the default recording (docs/api.md).

Both ship inside the wheel, so ``python -m bayescrash.study damping`` runs from any
folder; the repository's top-level ``studies/`` and ``data/nhtsa-15005-reconstruction``
are links to these folders (one copy).
"""

from __future__ import annotations

import os
from pathlib import Path

#: This folder (package data lives beside this file).
RESOURCES = Path(__file__).resolve().parent
#: The bundled study files, ``NAME.toml``.
STUDIES = RESOURCES / "studies"
#: Model-form corrections of predicted quantities, fitted on a development set
#: (:mod:`bayescrash.propagation.model_form`).
MODEL_FORM = RESOURCES / "model_form.json"
#: The bundled default recording, relative to the data directory.
DEFAULT_RECORDING = Path("nhtsa-15005-reconstruction") / "recording.csv"


def data_dir() -> Path:
    """Folder holding the default recording: env ``BAYESCRASH_DATA``, else the package's."""
    env = os.environ.get("BAYESCRASH_DATA")
    return Path(env) if env else RESOURCES


def default_recording_path() -> Path:
    """Path of the bundled default recording (``BAYESCRASH_DATA`` may move it)."""
    return data_dir() / DEFAULT_RECORDING


def study_names() -> list[str]:
    """Names of the bundled studies (``damping``, ``paper``, ``stiffness``)."""
    return sorted(p.stem for p in STUDIES.glob("*.toml"))


def repo_root() -> Path:
    """The folder holding the ``bayescrash`` package (the checkout, in development)."""
    return RESOURCES.parents[1]
