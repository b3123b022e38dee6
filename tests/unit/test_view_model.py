"""What `maglev view` shows, without ROS or a browser: maglev_tools.view_model (the data),
view_page (the page on a viser server, read back from its handles) and view_link.find_target
(which stack the view follows)."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from maglev_description import scene
from maglev_description.machine import COIL_NAMES, DEFAULT
from maglev_tools import view_model
from maglev_tools.view_model import Inbox, Model, Status

PLANT, CONTROLLER = view_model.PLANT_LABEL, view_model.CONTROLLER_LABEL


def plant_row(t, pose=(0.0,) * 6, currents=None):
    return [t, *pose, *(np.zeros(len(COIL_NAMES)) if currents is None else currents)]


def controller_row(t, reference=(0.0,) * 6, estimate=(0.0,) * 6):
    return [t, *estimate, *reference]


def model_of(inbox, now_s=0.0, model=None):
    model = model or Model()
    model.apply(inbox.take(), now_s)
    return model


@pytest.mark.parametrize("label,values", [
    ("coil", plant_row(0.0)),  # another array's label
    (PLANT, plant_row(0.0)[:-1]),  # one value short
    (PLANT, plant_row(math.nan)),  # not finite
    (PLANT, plant_row(0.0, pose=(0, 0, math.inf, 0, 0, 0)))])
def test_a_display_array_of_another_kind_length_or_with_a_non_finite_value_is_refused(label,
                                                                                     values):
    inbox = Inbox()
    inbox.put_plant(label, values)
    assert inbox.refused == 1
    assert model_of(inbox).pose is None


def test_the_plots_keep_the_last_window_of_plant_time_and_start_again_when_it_goes_back():
    inbox = Inbox()
    for k in range(101):  # 0 .. 10 s
        inbox.put_plant(PLANT, plant_row(0.1 * k))
    m = model_of(inbox)
    t = m.axis_series("z")[0]
    assert t[-1] == pytest.approx(10.0) and t[0] >= 10.0 - view_model.WINDOW_S - 1e-9
    assert t[0] == pytest.approx(5.0)
    inbox.put_plant(PLANT, plant_row(0.2))  # a plant started again: its time starts anew
    assert list(model_of(inbox, model=m).axis_series("z")[0]) == [0.2]


def test_the_reference_is_held_from_the_controller_sample_at_or_before_each_plant_time():
    inbox = Inbox()
    for t in (0.5, 1.5, 2.5):
        inbox.put_plant(PLANT, plant_row(t))
    inbox.put_controller(CONTROLLER, controller_row(1.0, reference=(0, 0, 0.0, 0, 0, 0)))
    inbox.put_controller(CONTROLLER, controller_row(2.0, reference=(0, 0, 100e-6, 0, 0, 0)))
    _, truth, ref = model_of(inbox).axis_series("z")
    assert math.isnan(ref[0])  # before the controller's first sample
    assert ref[1:] == pytest.approx([0.0, 100.0])  # um
    assert truth == pytest.approx([0.0, 0.0, 0.0])


def test_the_texts_show_the_body_the_mode_the_faults_and_the_diagnostics():
    inbox = Inbox()
    inbox.put_link("/maglev · ROS_DOMAIN_ID 7", True)
    on_stops = -DEFAULT.stops.translation_m
    inbox.put_plant(PLANT, plant_row(1.25, pose=(0, 0, on_stops, 0, 0, 1e-3)))
    inbox.put_statuses([Status("/maglev/controller: control loop", 2, "z1 stuck",
                               {"mode": "landing", "fault": "", "faulty_sensors": "z1",
                                "lost_coils": ""}),
                        Status("/maglev/plant: plant", 0, "running", {})])
    m = model_of(inbox, now_s=100.0)
    assert m.axis_text("z") == f"z = {on_stops * 1e6:.1f} µm"
    assert m.axis_text("yaw") == "yaw = 1000.0 µrad"
    assert m.mode_text() == "landing (faulty sensors: z1)"
    assert m.stack_text(100.0) == "/maglev · ROS_DOMAIN_ID 7 · plant time 1.250 s"
    assert "no display data for 5 s" in m.stack_text(100.0 + 5.0)
    assert m.diagnostics_text().splitlines()[0].startswith("**ERROR** `/maglev/controller")


def test_another_stack_clears_what_the_last_one_showed():
    inbox = Inbox()
    inbox.put_link("/maglev · ROS_DOMAIN_ID 7", True)
    inbox.put_plant(PLANT, plant_row(3.0))
    m = model_of(inbox)
    inbox.put_link("no stack (none recorded: start one with `maglev up`)", False)
    m = model_of(inbox, model=m)
    assert m.pose is None and m.stack_text(0.0).startswith("no stack")


@pytest.mark.parametrize("axis,text,name,value", [
    ("z", "100um", "setpoint.z", 1e-4), ("yaw", "1mrad", "setpoint.yaw", 1e-3),
    ("x", "-0.05mm", "setpoint.x", -5e-5)])
def test_a_set_point_step_becomes_a_parameter_set_in_si(axis, text, name, value):
    r = view_model.step_request(axis, text)
    assert (r.kind, r.node, r.name) == ("set", "controller", name)
    assert r.value == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize("axis,text,match", [
    ("roll", "100um", "not a unit of angle"), ("z", "abc", "not a number"),
    ("w", "1mm", "not one of")])
def test_a_bad_set_point_step_is_refused_with_the_reason(axis, text, match):
    with pytest.raises(ValueError, match=match):
        view_model.step_request(axis, text)


# --- the page on a viser server (no browser) -------------------------------------------------

@pytest.fixture
def page():
    import contextlib
    import io

    import viser

    from maglev_tools import view_page

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    sent, said = [], []
    p = view_page.Page(server, sent.append, said.append, magnification=50.0)
    p.sent, p.said = sent, said
    yield p
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def test_the_body_is_drawn_at_the_magnified_true_pose_and_the_coils_by_their_current(page):
    inbox = Inbox()
    currents = np.zeros(len(COIL_NAMES))
    currents[0], currents[1] = DEFAULT.current_limit_a, -DEFAULT.current_limit_a  # A, A'
    yaw = 2e-3
    inbox.put_plant(PLANT, plant_row(1.0, pose=(10e-6, 0, -1e-3, 0, 0, yaw), currents=currents))
    inbox.put_statuses([Status("/maglev/controller: control loop", 2, "",
                               {"mode": "idle", "lost_coils": "G", "faulty_sensors": "x1"})])
    inbox.put_link("/maglev · ROS_DOMAIN_ID 7", True)
    inbox.put_faults({"G"}, {"x1"})
    page.refresh(model_of(inbox), 0.0)
    # 50 times the displacement; the yaw, 50 times, about z: (cos(a/2), 0, 0, sin(a/2))
    assert page.body.position == pytest.approx((50 * 10e-6, 0.0, 50 * -1e-3))
    a = 50 * yaw
    assert page.body.wxyz == pytest.approx((math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)))

    def shows(handle, rgba):  # the colour, to the rounding of a channel to 255 steps
        return np.max(np.abs(np.array(handle.color, float) - 255 * np.array(rgba[:3]))) <= 1

    # +limit red, -limit blue, 0 A grey; G named lost, sensor x1 named faulty: magenta
    assert shows(page.coils[0], scene.POSITIVE_RGBA) and shows(page.coils[1], scene.NEGATIVE_RGBA)
    assert shows(page.coils[2], scene.ZERO_RGBA)
    assert shows(page.coils[COIL_NAMES.index("G")], scene.FAILED_RGBA)
    assert shows(page.sensors[DEFAULT.sensor_names.index("x1")], scene.FAILED_RGBA)
    assert shows(page.sensors[DEFAULT.sensor_names.index("z1")], scene.SENSOR_RGBA)
    assert page.z.value == "z = -1000.0 µm"


def test_a_bad_step_is_said_on_the_page_and_not_sent(page):
    page.axis.value, page.value.value = "z", "12 parsecs"
    page._step()
    assert page.sent == [] and "step not sent" in page.said[-1]
    page.value.value = "100um"
    page._step()
    assert page.sent[-1].name == "setpoint.z" and page.sent[-1].value == pytest.approx(1e-4)


def test_the_page_refuses_a_magnification_that_is_not_a_positive_number():
    from maglev_tools import view_page
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="magnification"):
            view_page.Page(None, print, print, magnification=bad)


# --- which stack the view follows ------------------------------------------------------------

def _record(tmp_path, pid, domain=42, namespace="/maglev"):
    import json
    (tmp_path / "maglev-up.json").write_text(json.dumps(
        {"pid": pid, "domain_id": domain, "namespace": namespace}))


def test_the_view_follows_the_live_recorded_stack_and_says_why_there_is_none(tmp_path,
                                                                             monkeypatch):
    from maglev_tools import view_link
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    target, why = view_link.find_target()
    assert target is None and why.startswith("no stack (none recorded")
    _record(tmp_path, os.getpid(), domain=42)
    target, _ = view_link.find_target()
    assert target == view_link.Target(42, "/maglev", os.getpid())
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    _record(tmp_path, gone.pid)
    target, why = view_link.find_target()
    assert target is None and f"pid {gone.pid} has ended" in why
    monkeypatch.setenv("ROS_DOMAIN_ID", "9")  # a stack named: in the user's domain
    target, _ = view_link.find_target("other")
    assert target == view_link.Target(9, "/other", None)
