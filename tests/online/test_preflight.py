"""Before the actuator moves (gaitcast.online.preflight, docs/online.md "Before the first ENABLE"):
the bundle's limits reach the device and are read back, the CAN motor answers with the expected ID
in MIT mode, the first measured angle is inside the limits, and the zero position is recorded."""
import json
import math
import shutil
import time

import pytest

from gaitcast_sim import Simulator
from gaitcast.limits import DEFAULT_LIMITS, Limits
from gaitcast.link import open_link
from gaitcast.link import protocol as P
from gaitcast.online.preflight import PreflightError, check_first_angle, run_preflight, write_limits
from gaitcast.online.sinks import TargetSink
from gaitcast.online.zero import read_zero, record_zero, write_zero


def _can(tmp_path, **sim_kw):
    path = str(tmp_path / "slcan")
    return path, Simulator("can", interface="slcan", pty_link=path, **sim_kw)


def test_limits_reach_the_uart_device_and_clamp_there(tmp_path):
    lim = Limits(-2.0, 90.0, 300.0)
    path = str(tmp_path / "exo")
    with Simulator("uart", pty_link=path, start_angle_deg=30.0) as sim:
        sink = TargetSink(f"uart:{path}")
        try:
            rep = run_preflight(sink, lim)
            assert rep.device_limits == lim
            assert sim.device.config == {"watchdog_ms": 150, "min_angle_deg": -2.0,
                                         "max_angle_deg": 90.0, "max_rate_dps": 300.0}
            sink.enable()
            sink.send(110.0, 0.0, 0, 0)                 # beyond the new max: clamped by the device
            tel = []
            deadline = time.monotonic() + 5.0
            while not tel and time.monotonic() < deadline:
                tel = [r.obj for r in sink.poll() if r.kind == "telemetry"]
                time.sleep(0.002)
            assert tel and tel[0].faults & P.FAULT_JOINT_CLAMP
            assert sim.device.target_deg == pytest.approx(90.0)
        finally:
            sink.close()


def test_a_device_that_does_not_keep_the_limits_is_refused_naming_the_field(tmp_path):
    path = str(tmp_path / "exo")
    with Simulator("uart", pty_link=path):
        with open_link(f"uart:{path}") as link:
            real_get = link.get_config

            def ignoring_device():          # a firmware that answers CONFIG with its own max
                c = real_get()
                return P.Config(c.watchdog_ms, c.min_angle_deg, 120.0, c.max_rate_dps)
            link.get_config = ignoring_device
            with pytest.raises(PreflightError, match=r"max_angle \(device 120.0, bundle 90.0\)"):
                write_limits(link, Limits(0.0, 90.0, 300.0))


def test_bundle_limit_reaches_the_device_through_a_session(tmp_path):
    from session_fixtures import BUNDLE, bundle_recording, need_runtime
    need_runtime()
    from gaitcast.online.session import OnlineSession
    from gaitcast.online.sources import ReplaySource
    from gaitcast.runtime import Runtime

    bundle = tmp_path / "bundle"
    shutil.copytree(BUNDLE, bundle)
    man = json.loads((bundle / "manifest.json").read_text())
    man["safety"]["max_angle_deg"] = 40.0            # the bundle's limit, changed
    (bundle / "manifest.json").write_text(json.dumps(man, indent=2))
    path = str(tmp_path / "exo")
    with Simulator("uart", pty_link=path, start_angle_deg=20.0) as sim:
        sink = TargetSink(f"uart:{path}")
        try:
            s = OnlineSession(Runtime(bundle), ReplaySource(bundle_recording(), speed=1.0, duration_s=1.5),
                              sink, tmp_path / "log", pin_cpus=False).run()
        finally:
            sink.close()
        assert sim.device.config["max_angle_deg"] == 40.0
        assert sim.device.angle_deg <= 40.5
    assert s["counters"].get("event_preflight") == 1


@pytest.mark.parametrize("profile", ["legacy", "cubemars_v3"])
def test_can_wrong_motor_id_is_refused_saying_what_answered(tmp_path, profile):
    path, sim = _can(tmp_path, motor_id=2, profile=profile)
    with sim, open_link(f"can:slcan:{path}", profile=profile, motor_id=1, timeout_s=0.2) as link:
        sink = TargetSink(f"can:slcan:{path}", link=link)
        with pytest.raises(PreflightError, match="another motor ID answers"):
            run_preflight(sink, DEFAULT_LIMITS)
        assert sim.actuator.motor_mode == 0 or profile == "cubemars_v3"


def test_can_motor_not_in_mit_mode_is_refused_with_what_to_check(tmp_path):
    path, sim = _can(tmp_path, mit_mode=False)
    with sim, open_link(f"can:slcan:{path}", timeout_s=0.2) as link:
        with pytest.raises(PreflightError, match="nothing answered.*MIT"):
            run_preflight(TargetSink(f"can:slcan:{path}", link=link), DEFAULT_LIMITS)


def test_can_motor_range_must_cover_the_limits(tmp_path):
    path, sim = _can(tmp_path, gear_ratio=12.0)
    with sim, open_link(f"can:slcan:{path}", gear_ratio=12.0, timeout_s=0.2) as link:
        with pytest.raises(PreflightError, match="does not cover the limits"):
            run_preflight(TargetSink(f"can:slcan:{path}", link=link), DEFAULT_LIMITS)


def test_output_moved_by_a_rotor_turn_while_unpowered_is_caught_then_rezeroed(tmp_path):
    turn = 2 * math.pi / 9.0        # one rotor turn of the AK80-9 (9:1) at its output
    path, sim = _can(tmp_path, offset_rad=turn, start_angle_deg=90.0)
    with sim:
        with open_link(f"can:slcan:{path}", timeout_s=0.3) as link:
            with pytest.raises(PreflightError, match=r"130.0 deg lies outside.*\+1 turn"):
                run_preflight(TargetSink(f"can:slcan:{path}", link=link), DEFAULT_LIMITS)
            rec = record_zero(link, knee_angle_deg=90.0)      # gaitcast zero, leg at 90 deg
        assert rec["offset_rad"] == pytest.approx(turn, abs=1e-3)
        write_zero(tmp_path / "zero.json", rec)
        opts = read_zero(tmp_path / "zero.json")
        with open_link(f"can:slcan:{path}", timeout_s=0.3, **opts) as link:
            rep = run_preflight(TargetSink(f"can:slcan:{path}", link=link), DEFAULT_LIMITS)
            assert rep.first_angle_deg == pytest.approx(90.0, abs=0.2)
            assert link.enable().state == P.ACTIVE


def test_first_angle_rules():
    check_first_angle(0.0, DEFAULT_LIMITS)
    with pytest.raises(PreflightError, match="encoder"):
        check_first_angle(math.nan, DEFAULT_LIMITS)
    with pytest.raises(PreflightError, match="outside the limits"):
        check_first_angle(-20.0, DEFAULT_LIMITS)


def test_zero_file_errors_name_the_fix(tmp_path):
    from gaitcast.errors import ConfigError
    with pytest.raises(ConfigError, match="gaitcast zero"):
        read_zero(tmp_path / "missing.json")
    (tmp_path / "z.json").write_text('{"offset_rad": 1.0}')
    with pytest.raises(ConfigError, match="lacks gear_ratio"):
        read_zero(tmp_path / "z.json")


def test_gaitcast_zero_command_writes_the_offset(tmp_path, capsys):
    from gaitcast.cli import main
    path, sim = _can(tmp_path, offset_rad=0.5, start_angle_deg=0.0)
    with sim:
        rc = main(["zero", "--link", f"can:slcan:{path}", "--out", str(tmp_path / "z.json")])
    assert rc == 0
    assert read_zero(tmp_path / "z.json")["offset_rad"] == pytest.approx(0.5, abs=1e-3)
    assert "written to" in capsys.readouterr().out


def test_gaitcast_zero_refuses_uart():
    from gaitcast.cli import main
    assert main(["zero", "--link", "uart:/dev/null", "--out", "/tmp/never.json"]) != 0
