"""The identified-model cache: one JSON model file per twin physics and identification method.

Models live in ``$BADMINTON_TWIN_CACHE_DIR`` (default ``$XDG_CACHE_HOME/badminton-twin`` or
``~/.cache/badminton-twin``) as ``twin-model-<key>.json``, the key being
:meth:`Twin.physics_fingerprint` salted with the identification method's version, so a varied
twin, or a new identification method, gets its own model.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from badminton_twin.control.errors import ControlError
from badminton_twin.control.identify import (
    IDENTIFY_VERSION,
    IdentificationResult,
    IdentifyConfig,
    identify_twin,
)
from badminton_twin.control.lti import LtiModel, load_model_file, save_model_file
from badminton_twin.twin.model import Twin

#: Notes on what the cache does (the CLI prints them as ``badminton: note: ...``).
_log = logging.getLogger(__name__)

CACHE_ENV = "BADMINTON_TWIN_CACHE_DIR"


def cache_dir() -> Path:
    """Where identified twin models are cached (``$BADMINTON_TWIN_CACHE_DIR`` overrides)."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "badminton-twin"


def twin_fingerprint(twin: Twin) -> str:
    """The cache key of ``twin``: its physics fingerprint salted with the identification version."""
    return twin.physics_fingerprint(salt=f"identify-v{IDENTIFY_VERSION}")


def cached_model_path(twin: Twin) -> Path:
    """The cache file of ``twin``'s identified model (it may not exist yet)."""
    return cache_dir() / f"twin-model-{twin_fingerprint(twin)}.json"


def twin_model(twin: Twin, *, quiet: bool = False) -> tuple[LtiModel, Path]:
    """The identified model of ``twin``: from the cache, or identified now (and cached).

    A cache file that no longer loads is replaced by a new identification.
    """
    path = cached_model_path(twin)
    if path.is_file():
        try:
            return load_model_file(path), path
        except ControlError as exc:
            if not quiet:
                _log.info("re-identifying, the cached model is unusable (%s)", exc)
    if not quiet:
        _log.info("identifying the twin first (no cached model at %s)", path)
    result = identify_twin(Twin(model=twin.model), IdentifyConfig(), np.random.default_rng(0))
    save_model_file(result.model, path)
    return result.model, path


def identify_to_file(
    config: IdentifyConfig, seed: int, *, scene: str | Path | None = None, out: str | Path | None = None
) -> tuple[IdentificationResult, Path]:
    """Identify the twin of ``scene`` (default twin when None) and write the model to ``out``
    (default: the twin's cache file, which ``plan`` and ``serve --controller plan`` then use)."""
    twin = Twin(scene_path=scene)
    path = Path(out) if out is not None else cached_model_path(twin)
    result = identify_twin(twin, config, np.random.default_rng(seed))
    save_model_file(result.model, path)
    return result, path
