import subprocess
import sys

from gaitcast.cli import main


def test_synth_info_plot(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["synth", "--out", str(out), "--subjects", "2", "--speeds", "3.0", "--trials", "1",
                 "--duration", "12", "--channels", "RF,BF,VM,ST", "--emg-fs", "1000", "--seed", "3"]) == 0
    assert (out / "manifest.json").is_file()
    assert main(["data", "info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "S01/v3_t1" in text and "RF,BF,VM,ST" in text and "1000" in text and "strides" in text
    assert main(["data", "plot", str(out), "--out", str(tmp_path / "fig"), "--subject", "S02"]) == 0
    for name in ("decoupling_S02.png", "mask_S02_mean.png"):
        assert (tmp_path / "fig" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_input_is_a_clean_error(tmp_path, capsys):
    assert main(["data", "info", str(tmp_path / "missing")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["synth", "--out", str(tmp_path / "x"), "--channels", "RF,NOPE"]) == 2
    assert "unknown muscle" in capsys.readouterr().err


def test_help_without_torch():
    code = "import sys; sys.modules['torch'] = None; from gaitcast.cli import main; main(['data', '--help'])"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0 and "info" in r.stdout
