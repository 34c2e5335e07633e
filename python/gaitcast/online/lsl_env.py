"""The loopback-only Lab Streaming Layer environment, set before pylsl loads liblsl.

liblsl reads its configuration once, when the library loads (at `import pylsl`), from the file
named by LSLAPICFG. So every gaitcast module that uses LSL gets pylsl through `import_pylsl()`,
which first points LSLAPICFG at the shipped loopback configuration (or at the user's own file) and
refuses to go on if pylsl was already imported under another configuration: a stream of muscle
signals must never be announced on the lab network by accident.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from gaitcast.errors import ConfigError

LOOPBACK_CFG = Path(__file__).with_name("lsl_loopback.cfg")
ENV_VAR = "LSLAPICFG"


def configure(cfg: str | os.PathLike | None = None) -> Path:
    """Point LSLAPICFG at `cfg` (default: the shipped loopback file) and return the path in force.

    Must run before pylsl is imported; afterwards only the configuration already loaded is
    accepted (liblsl cannot reload it)."""
    path = Path(cfg).expanduser().resolve() if cfg is not None else LOOPBACK_CFG.resolve()
    if not path.is_file():
        raise ConfigError(f"LSL configuration file {path} does not exist; pass an existing "
                          "lsl_api.cfg with --lsl-config, or omit it to use the loopback-only default")
    current = os.environ.get(ENV_VAR)
    if "pylsl" in sys.modules:
        if current is None or Path(current).resolve() != path:
            raise ConfigError(
                f"pylsl was imported before gaitcast configured LSL (LSLAPICFG={current!r}, wanted "
                f"{path}); liblsl reads its configuration only once, at import. Import pylsl through "
                "gaitcast.online.lsl_env.import_pylsl(), or set LSLAPICFG before starting Python")
        return path
    os.environ[ENV_VAR] = str(path)
    return path


def import_pylsl(cfg: str | os.PathLike | None = None):
    """Configure LSL (see `configure`) and import pylsl. Raises ConfigError when pylsl is missing."""
    configure(cfg)
    try:
        import pylsl  # deferred: pylsl (lsl extra)
    except ImportError as exc:  # pragma: no cover - pylsl is a dev requirement
        raise ConfigError(f"LSL sources need pylsl ({exc}); install it with "
                          "`pip install 'gaitcast[lsl]'`") from exc
    return pylsl
