"""LSL must be configured loopback-only before liblsl loads (at `import pylsl`)."""
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gaitcast.errors import ConfigError
from gaitcast.online import lsl_env


def _py(code: str, env=None) -> subprocess.CompletedProcess:
    e = {k: v for k, v in os.environ.items() if k != "LSLAPICFG"}
    e.update(env or {})
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, env=e, timeout=60)


def test_shipped_config_is_loopback_only():
    text = lsl_env.LOOPBACK_CFG.read_text()
    sections, cur = {}, None
    for line in text.splitlines():
        line = line.split(";")[0].strip()
        if line.startswith("["):
            cur = line.strip("[]")
            sections[cur] = {}
        elif "=" in line:
            k, v = (s.strip() for s in line.split("=", 1))
            sections[cur][k] = v
    assert sections["ports"]["IPv6"] == "disable"
    assert sections["multicast"]["ResolveScope"] == "machine"
    assert sections["multicast"]["ListenAddress"] == "127.0.0.1"
    assert sections["multicast"]["KnownPeers"] == "{}"


def test_variable_is_set_when_pylsl_is_imported():
    # A meta-path hook records LSLAPICFG at the moment pylsl's import starts.
    r = _py("""
        import os, sys
        seen = {}
        class Spy:
            def find_spec(self, name, path=None, target=None):
                if name == "pylsl" and "cfg" not in seen:
                    seen["cfg"] = os.environ.get("LSLAPICFG")
                return None
        sys.meta_path.insert(0, Spy())
        from gaitcast.online.lsl_env import import_pylsl, LOOPBACK_CFG
        import_pylsl()
        assert seen["cfg"] == str(LOOPBACK_CFG.resolve()), seen
        print("ok")
    """)
    assert r.returncode == 0, r.stderr
    assert "ok" in r.stdout


def test_overrides_a_stray_environment_value_with_the_loopback_file(tmp_path):
    stray = tmp_path / "lan.cfg"
    stray.write_text("[multicast]\nResolveScope = site\n")
    r = _py("""
        import os
        from gaitcast.online.lsl_env import import_pylsl
        import_pylsl()
        print(os.environ["LSLAPICFG"])
    """, env={"LSLAPICFG": str(stray)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(lsl_env.LOOPBACK_CFG.resolve())


def test_user_file_is_used_when_passed(tmp_path):
    own = tmp_path / "own.cfg"
    own.write_text("[multicast]\nResolveScope = machine\n")
    r = _py(f"""
        import os
        from gaitcast.online.lsl_env import import_pylsl
        import_pylsl({str(own)!r})
        print(os.environ["LSLAPICFG"])
    """)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(own.resolve())


def test_refuses_when_pylsl_was_imported_first():
    r = _py("""
        import pylsl
        from gaitcast.online.lsl_env import import_pylsl
        from gaitcast.errors import ConfigError
        try:
            import_pylsl()
        except ConfigError as e:
            print("refused:", e)
    """)
    assert r.returncode == 0, r.stderr
    assert "refused:" in r.stdout and "imported before gaitcast configured LSL" in r.stdout


def test_missing_user_file_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        lsl_env.configure(tmp_path / "nope.cfg")
