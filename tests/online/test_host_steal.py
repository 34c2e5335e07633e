"""Hypervisor steal accounting: parsed from /proc/stat's 8th value, reported per interval."""
import os

from gaitcast.online.host_steal import read_steal_ms, steal_between


def _stat(tmp_path, name, total, cpu0, cpu1):
    p = tmp_path / name
    p.write_text(f"cpu  10 0 5 100 0 0 0 {total} 0 0\ncpu0 5 0 2 50 0 0 0 {cpu0} 0 0\n"
                 f"cpu1 5 0 3 50 0 0 0 {cpu1} 0 0\nintr 123\nctxt 456\n")
    return str(p)


def test_steal_is_the_eighth_value_in_ms_and_differenced(tmp_path):
    hz = os.sysconf("SC_CLK_TCK")
    a = read_steal_ms(_stat(tmp_path, "a", 10, 4, 6))
    b = read_steal_ms(_stat(tmp_path, "b", 38, 4, 34))
    assert a == {"cpu": 10 * 1000 / hz, "cpu0": 4 * 1000 / hz, "cpu1": 6 * 1000 / hz}
    d = steal_between(a, b, cpu=1)
    assert d == {"host_steal_ms": round(28 * 1000 / hz, 1), "loop_cpu_steal_ms": round(28 * 1000 / hz, 1)}
    assert steal_between(a, b, cpu=-1) == {"host_steal_ms": round(28 * 1000 / hz, 1)}


def test_missing_or_foreign_stat_gives_nothing(tmp_path):
    assert read_steal_ms(str(tmp_path / "absent")) is None
    (tmp_path / "odd").write_text("intr 1\n")
    assert read_steal_ms(str(tmp_path / "odd")) is None
    assert steal_between(None, {"cpu": 1.0}) == {}
